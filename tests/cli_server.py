"""A fork server for the tests' command-line runs (conftest.run_cli).

Every `hcsynth ...` a test runs is a process of its own, as a user's would be, but forked from
this one, which has imported hcsynth and its libraries once: a run costs a fork instead of an
interpreter start and ~0.3 s of imports (there are about 370 runs in the suite). Each request
is one JSON line on stdin: {"args", "cwd", "env", "umask", "timeout", "out", "err"}; the child
changes to the cwd, takes the env and umask, writes its stdout and stderr to the two files and
runs `hcsynth.cli.main(args)` as cli.py does, ending through the interpreter's normal exit (atexit
handlers and finalizers run). The reply is one JSON line {"code": int} or {"timeout": true}.
HCSYNTH_TEST_SUBPROCESS=1 makes run_cli start a fresh interpreter per run instead.
"""

import json
import os
import signal
import sys
import time
import traceback

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

import importlib  # noqa: E402

# what nearly every command imports: once, here (the children find them loaded)
for _name in ("casadi", "numpy", "scipy.linalg", "yaml", "hcsynth.cli.main", "hcsynth.control.design"):
    importlib.import_module(_name)


def child(req: dict) -> None:
    os.chdir(req["cwd"])
    os.environ.clear()
    os.environ.update(req["env"])
    os.umask(req["umask"])
    for fd, path in ((1, req["out"]), (2, req["err"])):
        f = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
        os.dup2(f, fd)
        os.close(f)
    null = os.open(os.devnull, os.O_RDONLY)
    os.dup2(null, 0)
    os.close(null)
    sys.stdin = open(0, encoding="utf-8", closefd=False)
    sys.stdout = open(1, "w", encoding="utf-8", closefd=False)
    sys.stderr = open(2, "w", encoding="utf-8", errors="backslashreplace", closefd=False)
    signal.signal(signal.SIGINT, signal.default_int_handler)
    sys.argv = [os.path.join(ROOT, "cli.py"), *req["args"]]
    from hcsynth.cli import main

    try:
        code = main(req["args"])
    except SystemExit as e:
        code = e.code
    except BaseException:  # what an interpreter would print, and its exit status
        traceback.print_exc()
        code = 1
    raise SystemExit(code)  # the normal exit: atexit handlers and finalizers run


def serve() -> None:
    for line in sys.stdin:
        req = json.loads(line)
        pid = os.fork()
        if pid == 0:
            child(req)  # never returns
        deadline = time.monotonic() + req["timeout"]
        reply = None
        while reply is None:
            done, status = os.waitpid(pid, os.WNOHANG)
            if done:
                reply = {"code": os.waitstatus_to_exitcode(status)}
            elif time.monotonic() > deadline:
                os.kill(pid, signal.SIGKILL)
                os.waitpid(pid, 0)
                reply = {"timeout": True}
            else:
                time.sleep(0.002)
        sys.stdout.write(json.dumps(reply) + "\n")
        sys.stdout.flush()


if __name__ == "__main__":
    serve()
