"""What the graph tests share: a launch script run as a child process, and a check that a pid is gone."""

from __future__ import annotations

import re
import signal
import subprocess
import sys
import threading
from pathlib import Path

#: The launcher's line for each node it starts.
PID = re.compile(r'\[launch\] (\w+): started \(pid (\d+)\)')


class LaunchedScript:
    """A launch script run as a child process, its output collected by a thread."""

    def __init__(self, script: Path, *args: str, stop_timeout_s: float = 30.0) -> None:
        self.stop_timeout_s = stop_timeout_s
        self.proc = subprocess.Popen([sys.executable, str(script), '--sigint-timeout', '5', *args],
                                     stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        self.lines: list[str] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            self.lines.append(line)

    @property
    def text(self) -> str:
        return ''.join(self.lines)

    def pids(self) -> dict[str, int]:
        return {m.group(1): int(m.group(2)) for line in self.lines if (m := PID.search(line))}

    def stop(self) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
        code = self.proc.wait(timeout=self.stop_timeout_s)
        self._reader.join(timeout=5)
        return code


def gone(pid: int) -> bool:
    """True when ``pid`` has exited (no process, or a zombie)."""
    try:
        state = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()[0]
    except FileNotFoundError:
        return True
    return state in ('Z', 'X')
