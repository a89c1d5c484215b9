"""Compiled kernels are cached per version of their sources (flapping_sil._jit): numba
alone keeps a stale batch loop when only a model it inlines changes."""

from __future__ import annotations

import shutil
from pathlib import Path

import numba

from flapping_sil import _jit


def _copy_sources(dst: Path) -> Path:
    root = dst / "flapping_sil"
    for pattern in (*_jit.KERNEL_SOURCES, "cli/*.py"):
        for src in _jit.PACKAGE.glob(pattern):
            target = root / src.relative_to(_jit.PACKAGE)
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, target)
    return root


def test_an_edited_model_gets_a_cache_of_its_own(tmp_path):
    root = _copy_sources(tmp_path)
    before = _jit.kernel_fingerprint(root)
    assert before == _jit.kernel_fingerprint(_jit.PACKAGE)
    model = root / "models" / "nimble.py"
    model.write_text(model.read_text() + "\n# an edited model\n")
    assert _jit.kernel_fingerprint(root) != before
    assert _jit.cache_dir(root) != _jit.cache_dir(_jit.PACKAGE)


def test_files_outside_the_kernels_do_not_force_a_recompile(tmp_path):
    root = _copy_sources(tmp_path)
    before = _jit.kernel_fingerprint(root)
    main = root / "cli" / "main.py"
    main.write_text(main.read_text() + "\n# not a kernel\n")
    assert _jit.kernel_fingerprint(root) == before


def test_numba_caches_in_the_fingerprinted_folder(monkeypatch, tmp_path):
    assert numba.config.CACHE_DIR == str(_jit.cache_dir())
    assert numba.config.CACHE_DIR.endswith(f"kernels-{_jit.kernel_fingerprint()}")
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    assert _jit.cache_dir() == tmp_path / f"kernels-{_jit.kernel_fingerprint()}"
