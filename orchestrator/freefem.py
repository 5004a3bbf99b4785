"""Running FreeFem++: finding it, its environment, ``params.idp``, time limits, error mapping.

Nothing here knows about a particular stage. A stage prepares a run folder (mesh, params),
then calls :func:`run_script`, which copies the solver script and the shared library into the
folder, writes ``rerun.sh`` (the single command that repeats the run by hand), runs FreeFem++
without a shell under a wall-clock limit, streams its output to ``freefem.log`` and turns a
failure into a :class:`FreeFemError` quoting FreeFEM's own error line.
"""
from __future__ import annotations

import contextlib
import fcntl
import glob
import hashlib
import logging
import math
import os
import re
import shlex
import shutil
import signal
import subprocess
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Mapping, Sequence

from .resources import SCRIPTS_DIR, plugin_build_dir

LIB_DIR = SCRIPTS_DIR / "lib"
#: Our compiled FreeFEM plugins: their C++ sources, and where ff-c++ puts the .so files.
PLUGIN_DIR = SCRIPTS_DIR / "plugins"
PLUGIN_BUILD_DIR = plugin_build_dir()

#: Where Debian and Ubuntu put FreeFEM's plugins and its ``.idp`` library; their
#: ``/etc/freefem++.pref`` points elsewhere, so we set the paths ourselves.
SYSTEM_LOAD_DIRS = ("/usr/lib/freefem++", "/usr/lib/x86_64-linux-gnu/freefem++")
SYSTEM_INCLUDE_DIRS = ("/usr/include/freefem++/idp",)

#: Lines a script prints to report progress: ``slidepm-progress: <done> <total> <text>``.
PROGRESS_PREFIX = "slidepm-progress:"

INSTALL_HINT = (
    "FreeFem++ was not found. Install it with\n"
    "    sudo apt-get install freefem++ libfreefem++ libfreefem++-dev\n"
    "(or run `make setup`), or point SLIDEPM_FREEFEM at the FreeFem++ executable."
)


class FreeFemError(RuntimeError):
    """A FreeFem++ run that did not finish normally."""

    kind = "failed"

    def __init__(self, script: Path, returncode: int | None, error_line: str, log_path: Path):
        self.script = Path(script)
        self.returncode = returncode
        self.error_line = error_line
        self.log_path = Path(log_path)
        super().__init__(self._message())

    def _message(self) -> str:
        return (
            f"FreeFem++ {self.kind} in {self.script.name} (return code {self.returncode}): "
            f"{self.error_line or 'no error line in the log'}; full log: {self.log_path}"
        )


class FreeFemNotFound(FreeFemError):
    kind = "not found"

    def __init__(self, detail: str = ""):
        self.script = Path("-")
        self.returncode = None
        self.error_line = detail
        self.log_path = Path("-")
        RuntimeError.__init__(self, INSTALL_HINT + (f"\n({detail})" if detail else ""))


class FreeFemCompileError(FreeFemError):
    kind = "compile error"


class FreeFemLoadError(FreeFemError):
    kind = "plugin/include load error"


class FreeFemRuntimeError(FreeFemError):
    kind = "runtime error"


class FreeFemTimeout(FreeFemError):
    kind = "time limit exceeded"


_ERRORS_BY_CODE = {1: FreeFemCompileError, 2: FreeFemLoadError, 8: FreeFemRuntimeError}


class FreeFemKilled(FreeFemError):
    kind = "killed by a signal"


_STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


@contextlib.contextmanager
def _stop_signals_deferred():
    """Hold SIGINT, SIGTERM and SIGHUP while the child is started: their handlers (which raise)
    run when the block ends, where the caller's kill path already holds the child. A handler
    that ran inside Popen would leave the child running unreaped. Python runs handlers in the
    main thread only, so elsewhere there is nothing to defer."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    pending: list[int] = []
    previous = {signum: signal.getsignal(signum) for signum in _STOP_SIGNALS}
    for signum in _STOP_SIGNALS:
        signal.signal(signum, lambda number, _frame: pending.append(number))
    try:
        yield
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
        if pending:
            handler = previous[pending[0]]
            if callable(handler):
                handler(pending[0], None)
            elif handler == signal.SIG_DFL:
                os.kill(os.getpid(), pending[0])


def _die_with_parent() -> None:
    """In the FreeFEM child, before exec: a SIGKILL when slidepm dies, even by kill -9 (Linux
    prctl PR_SET_PDEATHSIG), so that no FreeFem++ is left running without its time limit."""
    try:
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def find_freefem() -> str:
    """Path of the FreeFem++ executable: ``$SLIDEPM_FREEFEM`` if set, else ``FreeFem++`` on PATH."""
    override = os.environ.get("SLIDEPM_FREEFEM")
    if override:
        if Path(override).is_file() and os.access(override, os.X_OK):
            return override
        raise FreeFemNotFound(f"SLIDEPM_FREEFEM={override} is not an executable file")
    for name in ("FreeFem++", "freefem++"):
        found = shutil.which(name)
        if found:
            return found
    raise FreeFemNotFound()


def freefem_environment(extra_include: Sequence[Path] = (),
                        extra_load: Sequence[Path] = ()) -> dict[str, str]:
    """The process environment with FF_LOADPATH and FF_INCLUDEPATH set (separator ``;``)."""
    env = dict(os.environ)
    load = [str(p) for p in extra_load] + [d for d in SYSTEM_LOAD_DIRS if Path(d).is_dir()]
    include = [str(p) for p in extra_include] + [str(LIB_DIR)]
    include += [d for d in SYSTEM_INCLUDE_DIRS if Path(d).is_dir()]
    if env.get("FF_LOADPATH"):
        load.append(env["FF_LOADPATH"])
    if env.get("FF_INCLUDEPATH"):
        include.append(env["FF_INCLUDEPATH"])
    env["FF_LOADPATH"] = ";".join(load)
    env["FF_INCLUDEPATH"] = ";".join(include)
    return env


# ---------------------------------------------------------------------------------------------
# params.idp
# ---------------------------------------------------------------------------------------------
_IDENTIFIER = re.compile(r"^[A-Za-z][A-Za-z0-9]+$")  # FreeFEM ignores one-letter macro names

ParamValue = int | float | bool | Sequence[float] | Sequence[int]
#: Numbers in one FreeFEM array literal, at most ("Sorry number of parameters > 1024").
ARRAY_LITERAL_MAX = 1000


def _format_real(value: float, name: str) -> str:
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"parameter {name} is not a finite number: {value}")
    return repr(value) if value != int(value) or abs(value) >= 1e15 else f"{value:.1f}"


def format_params(values: Mapping[str, ParamValue], header: str = "") -> str:
    """FreeFEM source declaring each value; only numbers and arrays of numbers are accepted."""
    lines = ["// Generated by slidepm: numbers only, no user text. Edit the case file instead."]
    if header:
        lines += [f"// {line}" for line in header.splitlines()]
    for name, value in values.items():
        if not _IDENTIFIER.match(name):
            raise ValueError(f"parameter name {name!r} is not a FreeFEM identifier of 2+ chars")
        if isinstance(value, bool):
            lines.append(f"bool {name} = {'true' if value else 'false'};")
        elif isinstance(value, int):
            lines.append(f"int {name} = {value};")
        elif isinstance(value, float):
            lines.append(f"real {name} = {_format_real(value, name)};")
        elif isinstance(value, (list, tuple)) or hasattr(value, "tolist"):
            items = list(value.tolist() if hasattr(value, "tolist") else value)
            if not items:
                # FreeFEM has no empty array literal; an array of size 0 is declared so.
                kind = "int" if name.endswith("Int") else "real"
                lines.append(f"{kind}[int] {name}(0);")
            else:
                integers = all(isinstance(v, int) and not isinstance(v, bool) for v in items)
                kind = "int" if integers else "real"
                text = [str(v) if integers else _format_real(v, name) for v in items]
                if len(text) <= ARRAY_LITERAL_MAX:
                    lines.append(f"{kind}[int] {name} = [{', '.join(text)}];")
                else:   # a literal holds at most 1024 numbers: declared, then filled by parts
                    lines.append(f"{kind}[int] {name}({len(text)});")
                    for start in range(0, len(text), ARRAY_LITERAL_MAX):
                        part = text[start:start + ARRAY_LITERAL_MAX]
                        lines.append(f"{name}({start}:{start + len(part) - 1}) = "
                                     f"[{', '.join(part)}];")
        else:
            raise TypeError(f"parameter {name}: unsupported type {type(value).__name__}")
    return "\n".join(lines) + "\n"


def write_params(path: Path, values: Mapping[str, ParamValue], header: str = "") -> Path:
    path = Path(path)
    path.write_text(format_params(values, header))
    return path


# ---------------------------------------------------------------------------------------------
# running
# ---------------------------------------------------------------------------------------------
@dataclass
class RunInfo:
    script: Path
    script_source: Path
    workdir: Path
    log_path: Path
    elapsed: float  # wall time, s
    returncode: int
    cpu_time: float = 0.0        # s, user + system CPU of the FreeFem++ process
    peak_memory_mb: float = 0.0  # MiB, its largest resident set


#: (CPU s, peak MiB) of every FreeFem++ run this process made, in order (see usage_since)
_USAGE: list[tuple[float, float]] = []


def usage_mark() -> int:
    """A mark for :func:`usage_since`: the FreeFem++ runs made so far in this process."""
    return len(_USAGE)


def usage_since(mark: int) -> dict[str, float]:
    """CPU time [s] summed and peak resident memory [MiB] (the largest) of the FreeFem++ runs
    made in this process since ``mark``: the cost of one stage, measured per child process, so
    neither other runs on the machine nor earlier runs of a worker enter it."""
    runs = _USAGE[mark:]
    return {"freefem_cpu_s": sum(c for c, _ in runs),
            "freefem_peak_memory_mb": max((m for _, m in runs), default=0.0),
            "freefem_runs": len(runs)}


def _wait_with_usage(proc: subprocess.Popen, timeout: float) -> tuple[float, float]:
    """Wait for ``proc`` (at most ``timeout`` s, then TimeoutExpired) and note its CPU time and
    peak memory from the kernel's accounting of that one child (os.wait4)."""
    deadline = time.monotonic() + timeout
    pause = 0.005
    while True:
        pid, status, usage = os.wait4(proc.pid, os.WNOHANG)
        if pid == proc.pid:
            proc.returncode = os.waitstatus_to_exitcode(status)
            cost = (usage.ru_utime + usage.ru_stime, usage.ru_maxrss / 1024.0)
            _USAGE.append(cost)
            return cost
        if time.monotonic() > deadline:
            raise subprocess.TimeoutExpired(proc.args, timeout)
        time.sleep(pause)
        pause = min(0.1, 2 * pause)


_log = logging.getLogger("slidepm")


_ERROR_PATTERNS = [
    re.compile(r"(Exec error.*|Error line.*|.*[Ee]rror\s*:.*|Assertion fail.*|.*Compile error.*)"),
    re.compile(r".*(load: .*|Load error.*|Error load.*)"),
]


def extract_error_line(log_text: str) -> str:
    """The most informative error line of a FreeFEM log (FreeFEM writes errors to stdout)."""
    lines = [ln.rstrip() for ln in log_text.splitlines()
             if ln.strip() and not ln.startswith("# slidepm")]
    for i, line in enumerate(lines):
        if "Compile error" in line or "Error line number" in line:
            context = " ".join(l.strip() for l in lines[max(0, i - 1): i + 2])
            return re.sub(r"\s+", " ", context)[:400]
    for pattern in _ERROR_PATTERNS:
        for line in lines:
            m = pattern.search(line)
            if m and "err code" not in line:
                return line.strip()[:400]
    for line in lines:
        if "err code" in line:
            return line.strip()[:400]
    return lines[-1][:400] if lines else ""


def resolve_script(name: str, override_dirs: Sequence[Path] = ()) -> Path:
    """The script to run: an engineer's edited copy in an override folder wins over ours."""
    for folder in override_dirs:
        candidate = Path(folder) / name
        if candidate.is_file():
            return candidate
    candidate = SCRIPTS_DIR / name
    if not candidate.is_file():
        raise FileNotFoundError(f"no FreeFEM script {name} in {SCRIPTS_DIR}")
    return candidate


_INCLUDE = re.compile(r'^\s*include\s+"([^"]+)"', re.MULTILINE)
_LOAD = re.compile(r'^\s*load\s+"([^"]+)"', re.MULTILINE)


def included_library(text: str) -> dict[str, str]:
    """The lib/*.idp files a FreeFEM script includes, directly or through another one."""
    found: dict[str, str] = {}
    pending = _INCLUDE.findall(text)
    while pending:
        name = pending.pop()
        path = LIB_DIR / name
        if name in found or not path.is_file():
            continue  # params.idp and system files are not ours
        found[name] = path.read_text()
        pending += _INCLUDE.findall(found[name])
    return found


def loaded_plugins(text: str) -> dict[str, str]:
    """Our plugins (name -> C++ source) that a script loads, directly or through lib/."""
    texts = [text] + list(included_library(text).values())
    names = {name for t in texts for name in _LOAD.findall(t)}
    return {name: (PLUGIN_DIR / f"{name}.cpp").read_text()
            for name in sorted(names) if (PLUGIN_DIR / f"{name}.cpp").is_file()}


class PluginBuildError(FreeFemNotFound):
    """One of our C++ plugins could not be compiled with ff-c++."""

    kind = "plugin build failed"

    def __init__(self, name: str, detail: str):
        self.script = PLUGIN_DIR / f"{name}.cpp"
        self.returncode = None
        self.error_line = detail
        self.log_path = PLUGIN_BUILD_DIR / f"{name}.log"
        RuntimeError.__init__(
            self,
            f"the FreeFEM plugin {self.script} could not be built with ff-c++ ({detail}); it "
            f"comes with libfreefem++-dev: run `make setup` (or sudo apt-get install "
            f"libfreefem++-dev), see {self.log_path}")


#: ff-c++ arguments of a plugin that can use a library beyond FreeFEM's: (files that must all
#: exist, as glob patterns; arguments). Without those files the plugin builds as its fallback
#: (slidepm_mumps.cpp: the script then uses FreeFEM's own solver). The MUMPS libraries are the
#: ones FreeFEM loads; their header and link names come with Debian's libmumps-seq-dev
#: (tools/install-freefem.sh).
PLUGIN_OPTIONAL_LIBRARIES = {
    "slidepm_mumps": (("/usr/include/dmumps_c.h", "/usr/include/mumps_seq/mpi.h",
                       "/usr/lib/*/libdmumps_seq.so"),
                      ["-DSLPM_WITH_MUMPS", "-I/usr/include/mumps_seq", "-ldmumps_seq",
                       "-lmumps_common_seq", "-lpord_seq", "-lmpiseq_seq"]),
}


def plugin_build_arguments(name: str) -> list[str]:
    """The extra ff-c++ arguments of plugin ``name`` on this machine (PLUGIN_OPTIONAL_LIBRARIES):
    none when one of the files they need is missing."""
    needed, arguments = PLUGIN_OPTIONAL_LIBRARIES.get(name, ((), []))
    return list(arguments) if needed and all(glob.glob(pattern) for pattern in needed) else []


def build_plugin(name: str) -> Path:
    """The compiled ``name.so`` of ``plugins/name.cpp``, built with ff-c++ when it is missing or
    older than its source or its build arguments (a stamp holds their hash). Safe when runs
    start in parallel: the build is locked and the library replaced atomically."""
    extra = plugin_build_arguments(name)
    return _build_library(name, PLUGIN_DIR / f"{name}.cpp", "ff-c++",
                          lambda c, src: [c, src, *extra], salt=" ".join(extra))


#: The library preloaded into FreeFem++ (plugins/slidepm_preload.c: a coarser clock() and a
#: line-buffered stdout; why, in its header).
PRELOAD_LIBRARY = "slidepm_preload"
#: glibc's allocator keeps freed memory instead of handing it back to the system at once:
#: FreeFEM allocates and frees its matrices every time step, and on a virtual machine the page
#: faults of re-touching returned memory cost a fifth of a flow's time (measured in
#: benchmarks/freefem_runtime.py). The peak memory is unchanged.
MALLOC_TUNABLES = ("glibc.malloc.mmap_threshold=268435456:glibc.malloc.trim_threshold=536870912:"
                   "glibc.malloc.top_pad=67108864")


def build_preload() -> Path:
    """The compiled plugins/slidepm_preload.c (cc), built like the plugins."""
    return _build_library(PRELOAD_LIBRARY, PLUGIN_DIR / f"{PRELOAD_LIBRARY}.c", "cc",
                          lambda c, src: [c, "-O2", "-shared", "-fPIC", src, "-o",
                                          f"{PRELOAD_LIBRARY}.so"])


def runtime_tuning() -> dict[str, str]:
    """Environment settings that make FreeFem++ faster and change none of its numbers: the
    allocator's tunables and the preloaded library (a coarser clock(), and a line-buffered
    stdout so that progress lines arrive as they are written). Empty with
    ``SLIDEPM_RUNTIME_TUNING=0`` (the benchmark's old path); a user's own GLIBC_TUNABLES or
    LD_PRELOAD is kept; the library is left out when it cannot be built (no C compiler)."""
    if os.environ.get("SLIDEPM_RUNTIME_TUNING", "1") == "0":
        return {}
    out = {} if os.environ.get("GLIBC_TUNABLES") else {"GLIBC_TUNABLES": MALLOC_TUNABLES}
    if not os.environ.get("LD_PRELOAD"):
        try:
            out["LD_PRELOAD"] = str(build_preload())
        except PluginBuildError as exc:
            _log.debug(f"FreeFem++ runs without the preloaded library: {exc}")
    return out


def _build_library(name: str, source: Path, compiler_name: str,
                   command: Callable[[str, str], list[str]], salt: str = "") -> Path:
    digest = hashlib.sha256(source.read_bytes() + salt.encode()).hexdigest()
    PLUGIN_BUILD_DIR.mkdir(parents=True, exist_ok=True)
    library = PLUGIN_BUILD_DIR / f"{name}.so"
    stamp = PLUGIN_BUILD_DIR / f"{name}.sha256"

    def fresh() -> bool:
        return library.is_file() and stamp.is_file() and stamp.read_text().strip() == digest

    if fresh():
        return library
    with open(PLUGIN_BUILD_DIR / f"{name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if fresh():
            return library
        compiler = shutil.which(compiler_name)
        if compiler is None:
            raise PluginBuildError(name, f"{compiler_name} is not on PATH")
        with tempfile.TemporaryDirectory(dir=PLUGIN_BUILD_DIR) as tmp:
            shutil.copy2(source, Path(tmp) / source.name)
            log_path = PLUGIN_BUILD_DIR / f"{name}.log"
            with open(log_path, "w") as log:
                proc = subprocess.run(command(compiler, source.name), cwd=tmp, stdout=log,
                                      stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
            built = Path(tmp) / f"{name}.so"
            if proc.returncode != 0 or not built.is_file():
                raise PluginBuildError(name, f"{compiler_name} returned {proc.returncode}")
            os.replace(built, library)
        stamp.write_text(digest + "\n")
    return library


def build_plugins() -> list[Path]:
    """Every plugin of plugins/*.cpp, and the preloaded library, built when stale (``make setup``
    calls this)."""
    return [build_plugin(source.stem) for source in sorted(PLUGIN_DIR.glob("*.cpp"))] + \
        [build_preload()]


def _copy_library(workdir: Path, script_text: str) -> None:
    """lib/*.idp and the plugins the script loads, into the run folder's lib/."""
    target = workdir / "lib"
    target.mkdir(exist_ok=True)
    for idp in LIB_DIR.glob("*.idp"):
        shutil.copy2(idp, target / idp.name)
    for name in loaded_plugins(script_text):
        shutil.copy2(build_plugin(name), target / f"{name}.so")


def _tuning_in_folder(workdir: Path) -> dict[str, str]:
    """runtime_tuning(), with the preloaded library copied into the run folder's lib/."""
    tuning = runtime_tuning()
    if "LD_PRELOAD" in tuning:
        local = workdir / "lib" / Path(tuning["LD_PRELOAD"]).name
        shutil.copy2(tuning["LD_PRELOAD"], local)
        tuning["LD_PRELOAD"] = str(local)
    return tuning


def _write_rerun(workdir: Path, script_name: str, executable: str,
                 tuning: Mapping[str, str] = {}) -> None:
    load = ";".join(["lib"] + [d for d in SYSTEM_LOAD_DIRS if Path(d).is_dir()])
    include = ";".join(["lib"] + [d for d in SYSTEM_INCLUDE_DIRS if Path(d).is_dir()])
    settings = "".join(f"{key}={shlex.quote(value)} " for key, value in tuning.items()
                       if key != "LD_PRELOAD")
    if "LD_PRELOAD" in tuning:
        settings += f'LD_PRELOAD="$(pwd)/lib/{Path(tuning["LD_PRELOAD"]).name}" '
    text = (
        "#!/bin/sh\n"
        "# Re-runs this stage by hand, exactly as slidepm ran it.\n"
        'cd "$(dirname "$0")"\n'
        f"FF_LOADPATH={shlex.quote(load)} FF_INCLUDEPATH={shlex.quote(include)} {settings}"
        f"{shlex.quote(executable)} -nw -v 0 {shlex.quote(script_name)}\n"
    )
    path = workdir / "rerun.sh"
    path.write_text(text)
    path.chmod(0o755)


def _pump(proc: subprocess.Popen, log, progress: Callable[[int, int, str], None] | None) -> None:
    """Copy FreeFem++'s output to its log, and pass its progress lines on."""
    assert proc.stdout is not None
    for line in proc.stdout:
        log.write(line)
        log.flush()
        if progress is not None and line.startswith(PROGRESS_PREFIX):
            parts = line[len(PROGRESS_PREFIX):].split(maxsplit=2)
            try:
                progress(int(parts[0]), int(parts[1]), parts[2].strip() if len(parts) > 2 else "")
            except (ValueError, IndexError):
                pass


def run_script(
    script_name: str,
    workdir: Path,
    *,
    timeout: float = 600.0,
    override_dirs: Sequence[Path] = (),
    progress: Callable[[int, int, str], None] | None = None,
    log_name: str = "freefem.log",
) -> RunInfo:
    """Copy ``script_name`` (and lib/) into ``workdir`` and run it there.

    ``workdir`` must already hold ``params.idp`` and any mesh the script reads.
    Raises a :class:`FreeFemError` subclass on failure or when ``timeout`` (s) is exceeded.
    """
    workdir = Path(workdir).resolve()
    workdir.mkdir(parents=True, exist_ok=True)
    executable = find_freefem()
    source = resolve_script(script_name, override_dirs)
    (workdir / "result.json").unlink(missing_ok=True)  # never read an earlier run's result
    target = workdir / script_name
    shutil.copy2(source, target)
    _copy_library(workdir, source.read_text())
    tuning = _tuning_in_folder(workdir)
    _write_rerun(workdir, script_name, executable, tuning)
    log_path = workdir / log_name
    env = freefem_environment(extra_include=[workdir / "lib"], extra_load=[workdir / "lib"])
    env.update(tuning)
    cmd = [executable, "-nw", "-v", "0", script_name]

    _log.debug(f"running {' '.join(shlex.quote(c) for c in cmd)} in {workdir}")
    start = time.monotonic()
    with open(log_path, "w", encoding="utf-8", errors="replace") as log:
        log.write(f"# slidepm: script {script_name} from {source}\n")
        log.write(f"# slidepm: command {' '.join(cmd)} (in {workdir})\n")
        log.flush()
        proc: subprocess.Popen | None = None
        timed_out = False
        cost = (0.0, 0.0)
        try:
            with _stop_signals_deferred():
                proc = subprocess.Popen(
                    cmd,
                    cwd=workdir,
                    env=env,
                    stdout=subprocess.PIPE,
                    stderr=subprocess.STDOUT,
                    stdin=subprocess.DEVNULL,
                    text=True,
                    errors="replace",
                    start_new_session=True,
                    preexec_fn=_die_with_parent,
                )
                reader = threading.Thread(target=_pump, args=(proc, log, progress), daemon=True)
                reader.start()
            cost = _wait_with_usage(proc, timeout)
        except subprocess.TimeoutExpired:
            timed_out = True
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
        except KeyboardInterrupt:
            if proc is not None:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
            raise
        reader.join(timeout=5)
        elapsed = time.monotonic() - start
        log.write(f"# slidepm: return code {proc.returncode}, wall time {elapsed:.2f} s\n")

    _log.debug(f"FreeFem++ {script_name} in {workdir}: return code {proc.returncode}, "
               f"{elapsed:.1f} s wall, {cost[0]:.1f} s CPU, {cost[1]:.0f} MiB")
    if timed_out:
        raise FreeFemTimeout(target, proc.returncode,
                             f"stopped after {timeout:g} s; raise the stage's time limit "
                             "(run.time_limit) or coarsen the mesh", log_path)
    if proc.returncode is not None and proc.returncode < 0:
        name = signal.Signals(-proc.returncode).name if -proc.returncode in signal.valid_signals() \
            else f"signal {-proc.returncode}"
        hint = (" (the system's out-of-memory killer sends it: coarsen the mesh)"
                if -proc.returncode == signal.SIGKILL else "")
        raise FreeFemKilled(target, proc.returncode, f"FreeFem++ was killed by {name}{hint}",
                            log_path)
    if proc.returncode != 0:
        text = log_path.read_text(errors="replace")
        cls = _ERRORS_BY_CODE.get(proc.returncode, FreeFemError)
        raise cls(target, proc.returncode, extract_error_line(text), log_path)
    return RunInfo(target, source, workdir, log_path, elapsed, proc.returncode, *cost)
