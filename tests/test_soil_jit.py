"""The numba cache guard of soil._jit: cached kernels are dropped when any source of the
package or a compile switch changes (numba itself only watches each kernel's own file)."""

from pathlib import Path

from soil._jit import drop_stale_caches


def test_stale_kernel_caches_are_dropped(tmp_path: Path) -> None:
    src = tmp_path / "pkg"
    src.mkdir()
    (src / "a.py").write_text("X = 1\n")
    (src / "b.py").write_text("Y = 2\n")
    cache = src / "__pycache__"
    assert drop_stale_caches(src, cache, "fastmath=True")  # no stamp yet: nothing trusted

    def fake_kernels() -> None:
        (cache / "a.f-1.py311.nbi").write_text("index")
        (cache / "a.f-1.py311.1.nbc").write_text("code")
        (cache / "b.pyc").write_text("bytecode")  # not numba's: never touched

    fake_kernels()
    assert not drop_stale_caches(src, cache, "fastmath=True")  # same sources and switches
    assert (cache / "a.f-1.py311.nbi").exists()
    (src / "b.py").write_text("Y = 3\n")  # another module than the kernel's own
    assert drop_stale_caches(src, cache, "fastmath=True")
    assert not list(cache.glob("*.nb?")) and (cache / "b.pyc").exists()
    fake_kernels()
    assert drop_stale_caches(src, cache, "fastmath=False")  # a switch changed
    assert not list(cache.glob("*.nb?"))
    assert not list(cache.glob("*.tmp*"))  # the stamp was written whole
