"""
Run a console script in the calling process, as the tests' in-process cases do (`run_script`).

The script runs as it would as a program (arm_ftc.entry.launch, with sys.argv set, and put back
after), with file descriptors 1 and 2 captured, so that what rcl writes from C is caught too.
An exception that escapes the script is recorded as its traceback, which is what the console
script would have printed.
"""
import os
import sys
import tempfile
import traceback


def capture(function):
    """Run `function` with fds 1 and 2 in temporary files; return (result, stdout, stderr)."""
    sys.stdout.flush()
    sys.stderr.flush()
    saved = os.dup(1), os.dup(2)
    streams = sys.stdout, sys.stderr
    with tempfile.TemporaryFile() as out, tempfile.TemporaryFile() as err:
        os.dup2(out.fileno(), 1)
        os.dup2(err.fileno(), 2)
        # Python's own streams on those descriptors (under pytest they are pytest's)
        sys.stdout, sys.stderr = (open(fd, 'w', closefd=False) for fd in (1, 2))
        try:
            result = function()
        finally:
            for stream in (sys.stdout, sys.stderr):
                stream.flush()
                stream.close()
            sys.stdout, sys.stderr = streams
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            for fd in saved:
                os.close(fd)
        texts = []
        for stream in (out, err):
            stream.seek(0)
            texts.append(stream.read().decode('utf-8', 'replace'))
    return result, texts[0], texts[1]


def run_case(name, arguments):
    """Run console script `name` with `arguments` as its sys.argv; return its exit status."""
    from arm_ftc.entry import launch
    saved, sys.argv = sys.argv, [name, *arguments]
    try:
        return launch(name)
    except SystemExit as exit_:
        return exit_.code if isinstance(exit_.code, int) else (0 if exit_.code is None else 1)
    except BaseException:
        sys.stderr.write(traceback.format_exc())
        return 1
    finally:
        sys.argv = saved


def run_script(name, *arguments):
    """Run console script `name` in this process; return (status, stdout lines, stderr lines)."""
    status, out, err = capture(lambda: run_case(name, list(arguments)))
    return status, out.splitlines(), err.splitlines()
