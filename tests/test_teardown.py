"""The quick exit of the ``python -m`` entry points (solver/teardown.py), and the cancel of
Snakemake's rescheduling timer (solver/study/rules.py)."""

import subprocess
import sys
import threading

from solver.study.rules import drop_scheduler_timers


def test_quick_exit_keeps_the_exit_code_the_atexit_handlers_and_the_output(tmp_path):
    """What a process does at exit is unchanged: its code, its atexit handlers, a file it
    wrote and closed, and output it printed without flushing."""
    done = tmp_path / "atexit.txt"
    code = (
        "import atexit\n"
        "from solver.teardown import quick_exit\n"
        f"atexit.register(lambda: open({str(done)!r}, 'w').write('ran'))\n"
        f"with open({str(tmp_path / 'data.txt')!r}, 'w') as f:\n"
        "    f.write('x' * 100000)\n"
        "garbage = [[]]\n"
        "garbage[0].append(garbage)  # a reference cycle alive at exit\n"
        "print('unflushed', end='')\n"
        "quick_exit(3)\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 3, r.stderr
    assert r.stdout == "unflushed"
    assert done.read_text() == "ran"
    assert (tmp_path / "data.txt").read_text() == "x" * 100000


def test_quick_exit_of_an_entry_point_returns_its_code():
    r = subprocess.run([sys.executable, "-m", "solver.study.markers"], capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 2 and "usage" in r.stderr


class JobScheduler:
    """Stands in for Snakemake's: the timer's function is a lambda of a method of this
    name, as in snakemake/scheduling/job_scheduler.py."""

    def _schedule_reevalutation(self, delay):
        t = threading.Timer(delay, lambda: None)
        t.start()
        return t


def test_drop_scheduler_timers_cancels_snakemakes_timers_only():
    theirs = JobScheduler()._schedule_reevalutation(600)
    other = threading.Timer(600, lambda: None)
    other.start()
    try:
        assert drop_scheduler_timers() == 1
        theirs.join(timeout=30)
        assert not theirs.is_alive() and theirs.finished.is_set()
        assert other.is_alive() and not other.finished.is_set()
        assert drop_scheduler_timers() == 0  # a cancelled timer is not counted again
    finally:
        theirs.cancel()
        other.cancel()
