"""Compilation cache folders that only their owner can write, one per kind of host CPU.

jaxplan loads compiled programs from disk: its own store of compiled stages
(:func:`jaxplan.planner.set_executable_cache`, pickles of XLA executables) and JAX's
persistent compilation cache, which the ``jaxplan`` command turns on. Both hold native code,
and a pickle runs code as it is read, so whoever can write into such a folder can run code in
the next process that loads from it. Hence:

* the folders jaxplan creates are private (mode 0700, whatever the umask);
* a folder is used only if it and each folder above it up to the cache's root belong to this
  user and are not writable by group or others (:func:`unsafe_reason`), and a stored file only
  if the open file passes the same test (:func:`open_private`), before anything is unpickled;
* the folders are keyed by the host CPU (:func:`host_tag`: its model and feature flags), so a
  home directory shared by cluster nodes with different CPUs holds one subfolder per kind of
  CPU, and a program compiled for another CPU is never loaded: XLA's CPU loader only logs
  such a mismatch (``cpu_aot_loader.cc ... could lead to execution errors such as SIGILL``)
  and runs the program anyway;
* :func:`loads_are_noisy` says where loading is not quiet even on the CPU that compiled the
  program (jaxlib before 0.10.2 on a CPU with AVX-512; jaxlib 0.9.1 and 0.9.2 everywhere), so
  the caches stay off there.

Where the operating system has no user ids (Windows) the ownership checks are skipped.
"""

from __future__ import annotations

import functools
import hashlib
import os
import platform
import re
import stat
import warnings

#: ``/proc/cpuinfo`` fields that name the CPU and its instruction set (x86, Arm, POWER,
#: RISC-V); the clock, cache sizes, core ids and bug lists are left out
CPU_FIELDS = (
    "vendor_id",
    "cpu family",
    "model",
    "model name",
    "stepping",
    "flags",
    "CPU implementer",
    "CPU architecture",
    "CPU variant",
    "CPU part",
    "Features",
    "cpu",
    "isa",
    "uarch",
)
#: the first jaxlib whose CPU loader leaves LLVM's tuning flags out of its host check
QUIET_JAXLIB = (0, 10, 2)
#: jaxlibs that log ``pjrt_executable.cc ... Assume version compatibility`` for every
#: executable they load, on every CPU
NOISY_JAXLIBS = ((0, 9, 1), (0, 9, 2))
#: the folders already warned about (one warning per folder and process)
WARNED: set = set()


def cpu_tag(cpuinfo: str, machine: str, fallback: str = "") -> str:
    """The folder name for a host whose ``/proc/cpuinfo`` reads ``cpuinfo``.

    The first processor's :data:`CPU_FIELDS` (feature lists as sorted sets), hashed; where
    they are missing (not Linux), ``fallback`` is hashed instead (one folder per host).

    Args:
        cpuinfo: the text of ``/proc/cpuinfo`` (may be empty).
        machine: the architecture, ``platform.machine()``.
        fallback: what names the host where ``cpuinfo`` says nothing.

    Returns:
        ``cpu-<machine>-<16 hex digits>``.

    >>> a = cpu_tag("model name : X\\nflags : sse2 avx2\\n", "x86_64")
    >>> a == cpu_tag("model name : X\\nflags : avx2 sse2\\n", "x86_64"), a[:11]
    (True, 'cpu-x86_64-')
    >>> a == cpu_tag("model name : X\\nflags : sse2 avx2 avx512f\\n", "x86_64")
    False
    """
    fields: dict[str, str] = {}
    for line in cpuinfo.splitlines():
        if not line.strip():
            if fields:
                break  # the first processor's block
            continue
        key, sep, value = line.partition(":")
        key = key.strip()
        if sep and key in CPU_FIELDS and key not in fields:
            value = value.strip()
            if key in ("flags", "Features", "isa"):
                value = " ".join(sorted(set(value.split())))
            fields[key] = value
    text = repr(sorted(fields.items())) if fields else "host:" + fallback
    digest = hashlib.sha256(f"{machine}\n{text}".encode()).hexdigest()[:16]
    arch = re.sub(r"[^A-Za-z0-9_]", "_", machine) or "unknown"
    return f"cpu-{arch}-{digest}"


@functools.cache
def _cpuinfo() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as fh:
            return fh.read()
    except OSError:
        return ""


@functools.cache
def host_tag() -> str:
    """:func:`cpu_tag` of this host (read once per process)."""
    return cpu_tag(_cpuinfo(), platform.machine(), f"{platform.processor()}|{platform.node()}")


def host_folder(root: str) -> str:
    """The folder under a cache root for this host's kind of CPU."""
    return os.path.join(root, host_tag())


def jaxlib_version() -> str:
    """The installed jaxlib's version."""
    import jaxlib

    return jaxlib.__version__


def _version(text: str) -> tuple[int, ...]:
    return tuple(int(p) for p in re.findall(r"\d+", text)[:3])


def loads_are_noisy(version_text: str | None = None, cpuinfo: str | None = None, xla_flags=None) -> bool:
    """Whether loading a compiled CPU program logs warnings even on the CPU that compiled it.

    On a CPU with AVX-512 XLA adds LLVM's tuning flags ``+prefer-no-gather`` and
    ``+prefer-no-scatter`` to the target features of every CPU program; jaxlib before
    :data:`QUIET_JAXLIB` checks each ``+`` feature of a loaded program against the host's
    instruction set, which never lists tuning flags, and logs one line per flag and program
    (``cpu_aot_loader.cc ... could lead to execution errors such as SIGILL``).
    ``--xla_cpu_max_isa`` below AVX-512 in ``XLA_FLAGS`` avoids the flags. The jaxlibs of
    :data:`NOISY_JAXLIBS` also log a line per program loaded on every CPU.

    Args:
        version_text: a jaxlib version, default the installed one's.
        cpuinfo: the text of ``/proc/cpuinfo``, default this host's.
        xla_flags: default ``$XLA_FLAGS``.

    Returns:
        True where the caches would print such lines.

    >>> avx2, avx512 = "flags : sse2 avx2", "flags : sse2 avx2 avx512f"
    >>> [loads_are_noisy(v, avx512, "") for v in ("0.9.0", "0.10.1", "0.10.2")]
    [True, True, False]
    >>> [loads_are_noisy(v, avx2, "") for v in ("0.9.0", "0.9.2", "0.10.0")]
    [False, True, False]
    >>> loads_are_noisy("0.9.0", avx512, "--xla_cpu_max_isa=AVX2")
    False
    """
    version = _version(jaxlib_version() if version_text is None else version_text)
    if version >= QUIET_JAXLIB:
        return False
    if version in NOISY_JAXLIBS:
        return True
    cpuinfo = _cpuinfo() if cpuinfo is None else cpuinfo
    flags = os.environ.get("XLA_FLAGS", "") if xla_flags is None else xla_flags
    cap = re.search(r"--xla_cpu_max_isa=(\S+)", flags)
    if cap and "AVX512" not in cap.group(1).upper():
        return False
    return re.search(r"\bavx512", cpuinfo) is not None


@functools.cache
def noisy_here() -> bool:
    """:func:`loads_are_noisy` for this process (decided once)."""
    return loads_are_noisy()


def _owned_private(st: os.stat_result) -> str | None:
    """Why a file or folder with this status is not the user's alone (None if it is)."""
    if not hasattr(os, "geteuid"):
        return None
    if st.st_uid != os.geteuid():
        return f"owned by user id {st.st_uid}, not by you ({os.geteuid()})"
    if st.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
        who = " and ".join(
            w for w, bit in (("group", stat.S_IWGRP), ("others", stat.S_IWOTH)) if st.st_mode & bit
        )
        return f"writable by {who} (mode {stat.S_IMODE(st.st_mode):04o})"
    return None


def _chain(folder: str, root: str | None) -> list[str]:
    """``folder`` and its parents up to ``root`` (``folder`` alone if ``root`` is not above it)."""
    folder = os.path.abspath(folder)
    root = os.path.abspath(root) if root is not None else folder
    out = [folder]
    if os.path.commonpath([folder, root]) != root:
        return out
    while out[-1] != root:
        parent = os.path.dirname(out[-1])
        if parent == out[-1]:
            break
        out.append(parent)
    return out


def unsafe_reason(folder: str, root: str | None = None) -> str | None:
    """Why nothing may be loaded from ``folder`` (None: it is safe).

    ``folder`` and each folder above it up to ``root`` (default ``folder`` alone) must exist,
    belong to this user and not be writable by group or others (a symbolic link is judged by
    the folder it points to).

    Args:
        folder: the cache folder.
        root: the top of the cache, as jaxplan set it.

    Returns:
        A sentence naming the first folder that fails, or None.
    """
    for path in _chain(folder, root):
        try:
            st = os.stat(path)
        except OSError as e:
            return f"{path} cannot be read ({e.strerror})"
        if not stat.S_ISDIR(st.st_mode):
            return f"{path} is not a folder"
        why = _owned_private(st)
        if why is not None:
            return f"{path} is {why}"
    return None


def make_private(folder: str) -> None:
    """Create ``folder`` and the missing folders above it, each with mode 0700.

    Existing folders are left as they are. Raises ``OSError`` if one cannot be created.
    """
    missing = []
    path = os.path.abspath(folder)
    while not os.path.isdir(path):
        missing.append(path)
        parent = os.path.dirname(path)
        if parent == path:
            break
        path = parent
    for path in reversed(missing):
        try:
            os.mkdir(path, 0o700)
        except FileExistsError:
            continue  # another process made it; unsafe_reason judges it
        os.chmod(path, 0o700)  # the umask may have taken bits; 0700 whatever it is


def open_private(path: str):
    """The file ``path`` opened for reading in binary, if it is a regular file of this user
    that group and others cannot write (checked on the open file); else ``ValueError`` with
    the reason. ``OSError`` if it cannot be opened."""
    flags = os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_BINARY", 0)
    fd = os.open(path, flags)
    try:
        st = os.fstat(fd)
        why = "not a regular file" if not stat.S_ISREG(st.st_mode) else _owned_private(st)
        if why is not None:
            raise ValueError(f"{path} is {why}")
        return os.fdopen(fd, "rb")
    except BaseException:
        os.close(fd)
        raise


def warn_once(folder: str, text: str, category: type[Warning]) -> None:
    """Warn ``text`` unless ``folder`` was warned about already in this process."""
    if folder not in WARNED:
        WARNED.add(folder)
        warnings.warn(text, category, stacklevel=3)


def unsafe_message(folder: str, reason: str, what: str = "compiled stages are") -> str:
    """The warning for a folder nothing is loaded from (see :func:`unsafe_reason`)."""
    return (
        f"jaxplan: {what} not loaded from {folder}: {reason}, and whoever can write there could "
        "run code in this process; compiling afresh instead. Make the folders yours alone "
        "(chown, chmod 700) or choose another one ($JAXPLAN_CACHE_DIR, set_executable_cache)."
    )
