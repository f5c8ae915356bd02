"""`flonon ... | head`: a reader that goes away early ends the command quietly."""

import subprocess
import sys

SIGPIPE_STATUS = 128 + 13      # what a shell reports for a command ended by SIGPIPE


def _run_with_reader_gone(*args):
    # The read end is closed before the command has imported anything, so its
    # first write meets a closed pipe whatever the pipe's buffer size.
    proc = subprocess.Popen([sys.executable, "-m", "flonon_ti.cli", *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    proc.stdout.close()
    stderr = proc.stderr.read().decode()
    return proc.wait(timeout=300), stderr


def test_a_closed_pipe_prints_no_traceback():
    status, stderr = _run_with_reader_gone("reproduce", "--list")
    assert "Traceback" not in stderr and "BrokenPipeError" not in stderr, stderr
    assert stderr == ""
    assert status == SIGPIPE_STATUS


def test_help_into_a_closed_pipe_is_quiet():
    # argparse drops a failed write of its help itself and exits 0; nothing may reach stderr.
    status, stderr = _run_with_reader_gone("--help")
    assert stderr == ""
    assert status in (0, SIGPIPE_STATUS)


def test_an_open_pipe_gets_every_line():
    from flonon_ti.experiments import registry
    out = subprocess.run([sys.executable, "-m", "flonon_ti.cli", "reproduce", "--list"],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert [line.split("\t")[0] for line in out.stdout.splitlines()] == list(registry.names())
