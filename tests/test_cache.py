"""The compilation caches: private folders, nothing loaded that others could have written, one
folder per kind of host CPU, and no cache where loading would log false CPU errors."""

import os
import pickle
import shutil
import warnings

import jax
import numpy as np
import pytest

from jaxplan import _cache, cli, planner
from jaxplan.planner import UnsafeCacheWarning, plan_one

OCC = np.zeros((12, 12), bool)
OCC[3:9, 6] = True
OTHER_UID = 12345
#: two hosts of a cluster: the same model name, one with AVX-512
CPU_A = "processor : 0\nvendor_id : AuthenticAMD\nmodel name : AMD EPYC\nflags : fpu sse2 avx avx2\n\n"
CPU_B = CPU_A.replace("avx2", "avx2 avx512f avx512bw")


class _Planted:
    """A pickle that runs code when it is loaded: it makes the folder ``marker``."""

    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        return (os.mkdir, (self.marker,))


@pytest.fixture
def store(monkeypatch):
    """A clean executable store for one test: no stages in memory, no warnings given yet, a
    quiet jaxlib (the noisy case has its own test)."""
    monkeypatch.setattr(planner, "_STORE", [None])
    monkeypatch.setattr(_cache, "WARNED", set())
    monkeypatch.setattr(_cache, "noisy_here", lambda: False)
    planner._compiled.cache_clear()
    loads, load = [], planner._Stage._load
    monkeypatch.setattr(
        planner._Stage, "_load", lambda self, path: loads.append(load(self, path)) or loads[-1]
    )
    yield loads
    planner._compiled.cache_clear()


def _run(loads):
    planner._compiled.cache_clear()
    loads.clear()
    r = plan_one(OCC, (6, 2), (6, 10), planner="apf")
    return r, sum(x is not None for x in loads)


def _unsafe_warnings(record) -> list[str]:
    return [str(w.message) for w in record if issubclass(w.category, UnsafeCacheWarning)]


@pytest.fixture(scope="module")
def stored(tmp_path_factory):
    """A store filled by one run under a umask of 0 (its root, its folder and that run's
    report), shared by the tests."""
    root = tmp_path_factory.mktemp("stored") / "root"
    folder = root / "cpu" / "executables"
    saved = planner._STORE[0]
    planner._compiled.cache_clear()
    old = os.umask(0)
    try:
        planner.set_executable_cache(folder, root=root)
        with pytest.MonkeyPatch.context() as mp:
            mp.setattr(_cache, "noisy_here", lambda: False)
            first = plan_one(OCC, (6, 2), (6, 10), planner="apf")
    finally:
        os.umask(old)
        planner._STORE[0] = saved
        planner._compiled.cache_clear()
    assert len(os.listdir(folder)) == 2
    return folder, first, root


def _copy(stored, tmp_path):
    folder = tmp_path / "store"
    shutil.copytree(stored[0], folder)
    planner.set_executable_cache(folder)
    return folder


def _planted_store(tmp_path, stored):
    """A copy of the stored folder with every entry replaced by a planted pickle."""
    folder = _copy(stored, tmp_path)
    names = sorted(os.listdir(folder))
    for name in names:
        (folder / name).write_bytes(pickle.dumps(_Planted(tmp_path / "ran")))
        os.chmod(folder / name, 0o600)
    return folder, names, stored[1]


def test_a_folder_others_can_write_is_not_loaded_from(tmp_path, store, stored):
    """A group-writable store holding a planted pickle: nothing is unpickled (the planted code
    does not run), one warning names the folder, the stages are compiled afresh."""
    folder, _, first = _planted_store(tmp_path, stored)
    os.chmod(folder, 0o770)
    with warnings.catch_warnings(record=True) as record:
        warnings.simplefilter("always")
        again, loaded = _run(store)
    assert not (tmp_path / "ran").exists()
    assert loaded == 0 and np.array_equal(again.points, first.points)
    (text,) = _unsafe_warnings(record)  # one warning for the folder, not one per stage
    assert str(folder) in text and "writable by group" in text


def test_a_file_others_can_write_or_own_is_not_loaded(tmp_path, store, stored):
    """A private folder, but one planted entry group-writable and one owned by another user."""
    folder, names, first = _planted_store(tmp_path, stored)
    os.chmod(folder / names[0], 0o664)
    if os.geteuid() == 0:
        os.chown(folder / names[1], OTHER_UID, OTHER_UID)
    else:
        os.chmod(folder / names[1], 0o606)
    with warnings.catch_warnings(record=True) as record:
        warnings.simplefilter("always")
        again, loaded = _run(store)
    assert not (tmp_path / "ran").exists()
    assert loaded == 0 and np.array_equal(again.points, first.points)
    assert len(_unsafe_warnings(record)) == 1


@pytest.mark.skipif(os.geteuid() != 0, reason="making a folder of another user needs root")
def test_a_folder_of_another_user_is_not_loaded_from(tmp_path, store, stored):
    folder, _, _ = _planted_store(tmp_path, stored)
    os.chown(folder, OTHER_UID, OTHER_UID)
    with warnings.catch_warnings(record=True) as record:
        warnings.simplefilter("always")
        _, loaded = _run(store)
    assert not (tmp_path / "ran").exists() and loaded == 0
    (text,) = _unsafe_warnings(record)
    assert f"owned by user id {OTHER_UID}" in text


def test_a_writable_folder_between_the_root_and_the_store_is_refused(tmp_path):
    root = tmp_path / "root"
    (root / "a" / "b").mkdir(parents=True)
    for p in (root, root / "a", root / "a" / "b"):
        os.chmod(p, 0o700)
    assert _cache.unsafe_reason(root / "a" / "b", root) is None
    os.chmod(root / "a", 0o777)
    assert "a is writable by group and others" in _cache.unsafe_reason(root / "a" / "b", root)
    assert _cache.unsafe_reason(root / "a" / "b") is None  # without a root: the folder alone
    os.chmod(root / "a", 0o700)
    os.chmod(tmp_path, 0o777)  # above the root: not the cache's business
    try:
        assert _cache.unsafe_reason(root / "a" / "b", root) is None
    finally:
        os.chmod(tmp_path, 0o700)


def test_the_folders_and_entries_written_are_private(stored):
    """Whatever the umask, each folder the store creates is 0700 and each entry 0600."""
    folder, _, root = stored
    for p in (root, root / "cpu", folder):
        assert (p.stat().st_mode & 0o777) == 0o700, p
    files = os.listdir(folder)
    assert files and all((folder / f).stat().st_mode & 0o777 == 0o600 for f in files)


def test_a_stage_stored_on_another_cpu_is_not_looked_up(tmp_path, store, monkeypatch):
    """The store's key holds the host CPU: in a folder shared by two kinds of CPU, neither
    looks up the other's entries."""
    planner.set_executable_cache(tmp_path / "common")
    stage = planner._Stage("inflate-test", lambda o: o, named=False)
    sig = ("*", (((12, 12), "bool"),))
    files = []
    for text in (CPU_A, CPU_B, CPU_A):
        monkeypatch.setattr(_cache, "host_tag", lambda text=text: _cache.cpu_tag(text, "x86_64"))
        planner._environment_key.cache_clear()
        assert _cache.cpu_tag(text, "x86_64") in planner._environment_key()
        files.append(stage._file(sig))
    planner._environment_key.cache_clear()
    assert files[0] == files[2] != files[1]


@pytest.mark.skipif(_cache.noisy_here(), reason="this jaxlib logs false CPU errors: the caches stay off")
def test_a_stored_stage_loads_without_cpu_warnings(tmp_path, store, stored, capfd):
    _copy(stored, tmp_path)
    capfd.readouterr()
    _, loaded = _run(store)
    err = capfd.readouterr().err
    assert loaded == 2 and "cpu_aot_loader" not in err and "SIGILL" not in err


def test_where_loads_are_noisy_the_store_is_off_with_one_warning(tmp_path, store, monkeypatch):
    monkeypatch.setattr(_cache, "noisy_here", lambda: True)
    planner.set_executable_cache(tmp_path / "x")
    with warnings.catch_warnings(record=True) as record:
        warnings.simplefilter("always")
        assert planner._store_folder() is None and planner._store_folder() is None
    assert not (tmp_path / "x").exists()
    (text,) = _unsafe_warnings(record)
    assert "0.10.2" in text


def test_which_jaxlib_and_cpu_log_false_errors():
    """jaxlib before 0.10.2 on a CPU with AVX-512 (XLA adds the tuning flags
    +prefer-no-gather / +prefer-no-scatter there), unless XLA_FLAGS caps the ISA below it;
    jaxlib 0.9.1 and 0.9.2 everywhere ("Assume version compatibility" for every load)."""
    for version, cpu, flags, noisy in [
        ("0.9.0", CPU_B, "", True),
        ("0.9.1", CPU_A, "", True),
        ("0.9.2", CPU_A, "", True),
        ("0.10.0", CPU_A, "", False),
        ("0.10.1", CPU_B, "", True),
        ("0.10.2", CPU_B, "", False),
        ("0.12.1", CPU_B, "", False),
        ("0.9.0", CPU_A, "", False),
        ("0.9.0", CPU_B, "--xla_cpu_max_isa=AVX2", False),
        ("0.9.0", CPU_B, "--xla_cpu_max_isa=AVX512", True),
    ]:
        assert _cache.loads_are_noisy(version, cpu, flags) == noisy, (version, flags)


def test_the_cpu_tag_names_the_model_and_its_features():
    a = _cache.cpu_tag(CPU_A, "x86_64")
    assert a.startswith("cpu-x86_64-") and a != _cache.cpu_tag(CPU_B, "x86_64")
    assert a == _cache.cpu_tag(CPU_A.replace("sse2 avx", "avx sse2") + "processor : 1\nflags : x\n", "x86_64")
    assert a == _cache.cpu_tag(CPU_A.replace("\n\n", "\ncpu MHz : 3000.1\nbogomips : 5.0\n\n"), "x86_64")
    assert a != _cache.cpu_tag(CPU_A.replace("AMD EPYC", "AMD EPYC 9V74"), "x86_64")
    arm = "processor : 0\nFeatures : fp asimd sve\nCPU implementer : 0x41\nCPU part : 0xd40\n"
    assert _cache.cpu_tag(arm, "aarch64") != _cache.cpu_tag(arm.replace(" sve", ""), "aarch64")
    assert _cache.cpu_tag("", "arm64", "M2|host1") != _cache.cpu_tag("", "arm64", "M2|host2")
    assert _cache.host_tag() == _cache.host_tag() and _cache.host_tag().startswith("cpu-")


@pytest.fixture
def command_cache(monkeypatch):
    """The jaxplan command's cache set-up, undone afterwards (JAX's configuration included)."""
    names = (
        "jax_compilation_cache_dir",
        "jax_persistent_cache_min_compile_time_secs",
        "jax_persistent_cache_min_entry_size_bytes",
    )
    before = {n: getattr(jax.config, n) for n in names}
    monkeypatch.setattr(planner, "_STORE", [None])
    monkeypatch.setattr(_cache, "WARNED", set())
    monkeypatch.setattr(_cache, "noisy_here", lambda: False)
    monkeypatch.delenv("JAX_COMPILATION_CACHE_DIR", raising=False)
    yield
    for n, v in before.items():
        jax.config.update(n, v)


def test_the_command_keeps_one_private_folder_per_kind_of_cpu(tmp_path, monkeypatch, command_cache):
    root = tmp_path / "cache"
    monkeypatch.setenv(cli.CACHE_ENV, str(root))
    seen = []
    for text in (CPU_A, CPU_B):
        monkeypatch.setattr(_cache, "host_tag", lambda text=text: _cache.cpu_tag(text, "x86_64"))
        cli._use_cache(True)
        folder = jax.config.jax_compilation_cache_dir
        assert folder == str(root / _cache.cpu_tag(text, "x86_64"))
        assert planner._STORE[0] == (os.path.join(folder, "executables"), str(root))
        assert os.stat(folder).st_mode & 0o777 == os.stat(root).st_mode & 0o777 == 0o700
        seen.append(folder)
    assert seen[0] != seen[1]


def test_the_command_uses_no_cache_folder_that_others_can_write(tmp_path, monkeypatch, command_cache):
    root = tmp_path / "common"
    root.mkdir()
    os.chmod(root, 0o777)  # a lab's shared folder, or one under /tmp
    monkeypatch.setenv(cli.CACHE_ENV, str(root))
    before = jax.config.jax_compilation_cache_dir
    with warnings.catch_warnings(record=True) as record:
        warnings.simplefilter("always")
        cli._use_cache(True)
        cli._use_cache(True)
    assert jax.config.jax_compilation_cache_dir == before and planner._STORE[0] is None
    (text,) = _unsafe_warnings(record)
    assert str(root) in text and "writable by group and others" in text


def test_the_command_turns_no_cache_on_where_loads_are_noisy(tmp_path, monkeypatch, command_cache):
    monkeypatch.setattr(_cache, "noisy_here", lambda: True)
    monkeypatch.setenv(cli.CACHE_ENV, str(tmp_path / "c"))
    before = jax.config.jax_compilation_cache_dir
    with warnings.catch_warnings(record=True) as record:
        warnings.simplefilter("always")
        cli._use_cache(True)
    assert jax.config.jax_compilation_cache_dir == before and planner._STORE[0] is None
    assert not record and not (tmp_path / "c").exists()
