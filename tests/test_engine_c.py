"""C unit tests of the engine (tests/engine_c/test_engine.c), compiled and run here.

The C tests check model-file parse errors, the hanging string's closed-form stretch, that a
stuck string stays stuck, state round trips and corrupted-state fuzz, the run-time setters and
the MWD telemetry. They run plain and under AddressSanitizer/UBSan (gcc or clang); the engine
must also compile with the project's warning flags as a shared library and, for Windows, with
the ziglang cross compiler.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
ENGINE = ROOT / "fmu_src" / "engine"
TEST_C = ROOT / "tests" / "engine_c" / "test_engine.c"
FLAGS = ["-std=c11", "-O2", "-Wall", "-Wextra", "-Werror", "-ffp-contract=off"]


def _zig() -> list[str] | None:
    try:
        import ziglang  # noqa: F401
    except ImportError:
        return None
    return [sys.executable, "-m", "ziglang", "cc"]


def _compiler() -> list[str] | None:
    """A C compiler: cc or gcc on the path, else the ziglang package's clang."""
    for name in ("cc", "gcc", "clang"):
        path = shutil.which(name)
        if path:
            return [path]
    return _zig()


def _sources() -> list[str]:
    return [str(p) for p in sorted(ENGINE.glob("*.c"))]


def _build(cc: list[str], out: Path, extra: list[str]) -> None:
    cmd = [*cc, *FLAGS, *extra, f"-I{ENGINE}", str(TEST_C), *_sources(), "-lm", "-o", str(out)]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, f"compile failed: {' '.join(cmd)}\n{res.stderr}"


def _run(exe: Path) -> str:
    res = subprocess.run([str(exe)], capture_output=True, text=True, timeout=600)
    assert res.returncode == 0 and " 0 failures" in res.stdout, res.stdout + res.stderr
    return res.stdout


def _sanitizer_compiler() -> list[str] | None:
    for name in ("gcc", "clang", "cc"):
        path = shutil.which(name)
        if path:
            return [path]
    return None


def test_engine_c_unit_tests(tmp_path: Path) -> None:
    cc = _compiler()
    if cc is None:
        pytest.skip("no C compiler: neither cc/gcc/clang on PATH nor the ziglang package")
    exe = tmp_path / "ds_engine_test"
    _build(cc, exe, [])
    out = _run(exe)
    assert "checks" in out


def test_engine_c_unit_tests_sanitized(tmp_path: Path) -> None:
    cc = _sanitizer_compiler()
    if cc is None:
        pytest.skip("no gcc/clang on PATH for AddressSanitizer/UBSan")
    probe = tmp_path / "probe.c"
    probe.write_text("int main(void) { return 0; }\n")
    res = subprocess.run([*cc, "-fsanitize=address,undefined", str(probe), "-o",
                          str(tmp_path / "probe")], capture_output=True, text=True)
    if res.returncode != 0 or subprocess.run([str(tmp_path / "probe")]).returncode != 0:
        pytest.skip(f"{cc[0]} cannot build/run with -fsanitize=address,undefined")
    exe = tmp_path / "ds_engine_test_asan"
    _build(cc, exe, ["-g", "-fsanitize=address,undefined", "-fno-sanitize-recover=all"])
    _run(exe)


def test_engine_builds_as_shared_library(tmp_path: Path) -> None:
    cc = _compiler()
    if cc is None:
        pytest.skip("no C compiler: neither cc/gcc/clang on PATH nor the ziglang package")
    out = tmp_path / "libdrillsim_engine.so"
    cmd = [*cc, *FLAGS, "-fPIC", "-shared", *_sources(), "-lm", "-o", str(out)]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr
    nm = shutil.which("nm")
    if nm:  # no Python, no unresolved symbols beyond libc/libm
        syms = subprocess.run([nm, "-D", "--undefined-only", str(out)], capture_output=True,
                              text=True).stdout
        assert "Py" not in syms


@pytest.mark.parametrize("target", ["x86_64-windows-gnu", "x86_64-linux-gnu.2.17"])
def test_engine_cross_compiles(tmp_path: Path, target: str) -> None:
    zig = _zig()
    if zig is None:
        pytest.skip("the ziglang package is not installed")
    out = tmp_path / ("drillsim_engine.dll" if "windows" in target else "libengine.so")
    cmd = [*zig, "-target", target, *FLAGS, "-fPIC", "-shared", *_sources(), "-lm", "-o",
           str(out)]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert res.returncode == 0, f"{target}:\n{res.stderr}"
