"""`pantilt identify` (in-process): the shipped model files' tool, on the simulated reference rig."""

from __future__ import annotations

import pytest

identify_tool = pytest.importorskip('pantilt_tools.identify')

from pantilt_control.sysid import load_secondary_path  # noqa: E402


def test_identifies_the_secondary_path_of_the_reference_rig() -> None:
    ident = identify_tool.identify_secondary_path(frame_rate_hz=10.0, duration_s=60.0)
    for result in ident.results:
        assert result.model.delay == 2   # one frame of vision delay + the command acting from delivery on
        assert result.validation_fit_percent > 80.0   # limited by the harness event jitter (docs/avc.md)
        assert result.model.is_stable()
        assert result.model.dc_gain == pytest.approx(1.0, abs=0.03)   # the inner loop has no steady error
    assert 'delay=2 samples' in ident.report()


def test_main_saves_and_refuses_to_overwrite(tmp_path, capsys) -> None:
    out = tmp_path / 'model.yaml'
    assert identify_tool.main(['--duration', '40', '-o', str(out)]) == 0
    assert out.read_text().startswith('# Secondary path of the feedback AVC (pan, tilt), made by:\n'
                                      '#   pantilt identify --duration 40 -o ')
    load_secondary_path(out, sample_rate_hz=10.0)
    assert identify_tool.main(['--duration', '40', '-o', str(out)]) == 1
    assert 'refusing to overwrite' in capsys.readouterr().err


def test_main_refuses_a_bad_fit(tmp_path, capsys) -> None:
    out = tmp_path / 'model.yaml'
    # an excitation far below the measurement noise cannot be fitted well
    assert identify_tool.main(['--duration', '40', '--amplitude', '0.0001', '-o', str(out)]) == 1
    err = capsys.readouterr().err
    assert 'not saved' in err and 'fits badly' in err
    assert not out.exists()
