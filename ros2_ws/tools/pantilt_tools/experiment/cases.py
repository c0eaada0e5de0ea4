"""The paper's experiment: its 13 cases per controller, their scenario files and the paper's figures.

Tables 1 and 3 hold single-axis cases (five tone sets on yaw alone, the same on pitch alone), Tables 2 and 4
two-axis cases (one tone on both axes at once); Tables 1–2 are the ASC, 3–4 the feedback AVC. The paper
states no amplitude; the scenario files use 2° per tone (the disturbance issue's choice).
"""

from __future__ import annotations

import statistics
from dataclasses import dataclass, replace
from pathlib import Path

from pantilt_tools.experiment.scenario import ControllerSection, Scenario, load_scenario
from pantilt_tools.experiment.schema import ScenarioError

#: Column headings of the single-axis tables (1, 3) and of the two-axis tables (2, 4).
SINGLE_COLUMNS = ('0.3 Hz', '0.5 Hz', '0.6 Hz', '0.3 Hz + 0.5 Hz', '0.4 Hz + 0.6 Hz')
TWO_AXIS_COLUMNS = ('0.3 Hz', '0.5 Hz', '0.6 Hz')
#: Tone sets (Hz) per column.
TONES = {
    '0.3 Hz': (0.3,),
    '0.5 Hz': (0.5,),
    '0.6 Hz': (0.6,),
    '0.3 Hz + 0.5 Hz': (0.3, 0.5),
    '0.4 Hz + 0.6 Hz': (0.4, 0.6),
}

#: The paper's Tables 1–4, dB: PAPER[controller][kind][axis] = values per column.
PAPER = {
    'asc': {
        'single': {'yaw': (27.31, 24.55, 24.51, 23.0, 21.55), 'pitch': (26.11, 24.74, 23.61, 18.69, 19.82)},
        'two-axis': {'yaw': (17.88, 17.84, 16.98), 'pitch': (20.98, 16.96, 16.88)},
    },
    'avc': {
        'single': {'yaw': (26.08, 22.96, 18.64, 14.23, 12.18), 'pitch': (26.33, 21.87, 22.05, 13.17, 11.35)},
        'two-axis': {'yaw': (16.85, 15.62, 12.32), 'pitch': (16.78, 13.87, 15.61)},
    },
}
#: The averages as the paper's abstract and section 4 state them, dB.
PAPER_STATED_AVERAGES = {
    'asc': {'single-tone': 25.14, 'dual-tone': 20.77, 'two-axis': 17.57},
    'avc': {'single-tone': 23.0, 'dual-tone': 12.73, 'two-axis': 15.18},
}
TABLE_NUMBER = {('asc', 'single'): 1, ('asc', 'two-axis'): 2, ('avc', 'single'): 3, ('avc', 'two-axis'): 4}
CONTROLLER_TITLE = {'asc': 'ASC', 'avc': 'feedback AVC'}

SCENARIO_DIR = Path(__file__).resolve().parents[3] / 'scenarios'


@dataclass(frozen=True)
class Case:
    """One cell group of the paper's tables: a base-motion case.

    Attributes:
        kind: ``single`` (one axis moved) or ``two-axis`` (both moved at once).
        axis: the moved axis for single-axis cases (``yaw`` or ``pitch``), ``both`` otherwise.
        column: the table column (a key of :data:`TONES`).
    """

    kind: str
    axis: str
    column: str

    @property
    def slug(self) -> str:
        """File-name form: ``yaw-0.3``, ``pitch-0.3+0.5``, ``both-0.6``."""
        return f'{self.axis}-' + '+'.join(f'{f:g}' for f in TONES[self.column])

    @property
    def scenario_file(self) -> Path:
        """The case's scenario file in ros2_ws/scenarios/."""
        return SCENARIO_DIR / f'paper-{self.slug}.yaml'

    @property
    def scored_axes(self) -> tuple[str, ...]:
        """Axes whose attenuation fills the paper's table cells for this case."""
        return ('yaw', 'pitch') if self.axis == 'both' else (self.axis,)

    def paper_value(self, controller: str, axis: str) -> float:
        """The paper's attenuation for this case, controller and axis, dB."""
        columns = SINGLE_COLUMNS if self.kind == 'single' else TWO_AXIS_COLUMNS
        return PAPER[controller][self.kind][axis][columns.index(self.column)]

    @property
    def average_group(self) -> str:
        """Which of the paper's stated averages the case belongs to."""
        if self.kind == 'two-axis':
            return 'two-axis'
        return 'dual-tone' if len(TONES[self.column]) > 1 else 'single-tone'


def paper_cases() -> tuple[Case, ...]:
    """The 13 cases of the paper (per controller), in table order."""
    single = tuple(Case('single', axis, column) for axis in ('yaw', 'pitch') for column in SINGLE_COLUMNS)
    return single + tuple(Case('two-axis', 'both', column) for column in TWO_AXIS_COLUMNS)


def case_scenario(
    case: Case, controller: str, preset: str = 'default', scenario_dir: Path | None = None
) -> Scenario:
    """The scenario of ``case`` run with ``controller`` (``asc``/``avc``) and ``preset``.

    The base motion, rig and camera come from the case's scenario file; the controller section is replaced.

    Raises:
        ScenarioError: the file is missing or invalid.
    """
    path = (scenario_dir or SCENARIO_DIR) / case.scenario_file.name
    scenario = load_scenario(path)
    section = ControllerSection(type=controller, preset=preset, params={})
    from pantilt_tools.experiment.controllers import controller_parameters

    controller_parameters(section, 'controller.params')
    return replace(scenario, name=f'{case.slug}-{controller}', controller=section)


def _tone_frequencies(scenario: Scenario, axis: str) -> tuple[float, ...]:
    spec = scenario.disturbance.config().get(axis) or []
    comps = [spec] if isinstance(spec, dict) else spec
    if any(c.get('kind', 'tone') != 'tone' for c in comps) or not scenario.disturbance.moves(axis):
        return ()
    return tuple(sorted(round(float(c['frequency_hz']), 6) for c in comps))


def paper_case_for(scenario: Scenario) -> Case | None:
    """The paper's case whose tones the scenario's base motion has (amplitudes aside), if any."""
    yaw, pitch = _tone_frequencies(scenario, 'yaw'), _tone_frequencies(scenario, 'pitch')
    for case in paper_cases():
        tones = tuple(sorted(TONES[case.column]))
        expected = {'yaw': (tones, ()), 'pitch': ((), tones), 'both': (tones, tones)}[case.axis]
        if (yaw, pitch) == expected:
            return case
    return None


def paper_average(controller: str, group: str) -> float:
    """The mean of the paper's own table cells for an average group, dB (a check on its stated figure)."""
    values = [
        case.paper_value(controller, axis)
        for case in paper_cases()
        if case.average_group == group
        for axis in case.scored_axes
    ]
    return statistics.fmean(values)


__all__ = [
    'PAPER',
    'PAPER_STATED_AVERAGES',
    'SINGLE_COLUMNS',
    'TONES',
    'TWO_AXIS_COLUMNS',
    'Case',
    'ScenarioError',
    'case_scenario',
    'paper_average',
    'paper_case_for',
    'paper_cases',
]
