"""A generated folder judged as it is: ``ua.validate(folder)`` / ``underact validate --folder DIR``.

The model and laws come back from the manifest (origin, parameter set, requests); the folder's own C is
compiled in a build folder of the project's and judged; a hand edit is listed and caught by the numbers;
a folder whose inputs changed, or that is not ours, gets an error naming the file and the fix.
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import underact as ua
from underact.derive.errors import ModelError
from underact.derive.models import get
from underact.verify.compiled import toolchain

pytestmark = pytest.mark.skipif(not toolchain.available(toolchain.Tool.GCC), reason="gcc not installed")
CORPUS = Path(__file__).parent / "data" / "corpus"
SAMPLES = 2000


def _listing(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


@pytest.fixture()
def user_folder(tmp_path: Path) -> tuple[Path, Path]:
    """A newcomer's model file (copied: the test edits it) and the folder generated from it with an LQR."""
    model_file = tmp_path / "cart_pendulum.toml"
    shutil.copyfile(CORPUS / "cart_pendulum.toml", model_file)
    model = ua.load(model_file, cache=False)
    law = ua.controller(model, "lqr", set_point="upright")
    ua.generate(model, [law], tmp_path / "cart_c")
    return model_file, tmp_path / "cart_c"


def test_a_model_file_s_folder_is_rebuilt_from_its_manifest_and_passes(user_folder: tuple[Path, Path]) -> None:
    _, folder = user_folder
    before = _listing(folder)
    for precision in ("double", "float"):
        report = ua.validate(folder, precision=precision, samples=SAMPLES)
        assert report.passed and report.libm_only and report.edited_files == []
        assert report.source_folder == str(folder)
        assert any(f.name == "user_cart_pendulum_lqr_step" for f in report.functions)
    assert _listing(folder) == before  # nothing written into the user's folder


def test_a_hand_edit_is_listed_and_caught_by_the_numbers(user_folder: tuple[Path, Path]) -> None:
    _, folder = user_folder
    source = folder / "user_cart_pendulum_dynamics.c"
    text = source.read_text()
    # the first floating constant of the kernels, changed in its third digit
    match = re.search(r"(?<![\w.])(\d\.\d{2})(\d*e[-+]\d+)", text)
    assert match is not None
    digits = match.group(1)
    changed = digits[:-1] + str((int(digits[-1]) + 3) % 10)
    source.write_text(text[: match.start()] + changed + match.group(2) + text[match.end() :])
    report = ua.validate(folder, precision="double", samples=SAMPLES)
    assert report.edited_files == ["user_cart_pendulum_dynamics.c"]
    assert not report.passed
    assert max(f.max_error_to_bound for f in report.functions) > 1.0


def test_a_changed_model_file_is_refused_naming_it(user_folder: tuple[Path, Path]) -> None:
    model_file, folder = user_folder
    model_file.write_text(model_file.read_text().replace("value = 0.15", "value = 0.16"))
    with pytest.raises(ModelError, match=r"manifest\.json: origin\.source = .*cart_pendulum\.toml.*changed since"):
        ua.validate(folder, samples=SAMPLES)
    model_file.unlink()
    with pytest.raises(ModelError, match=r"model file the folder was generated from is gone.*fix: pass the model"):
        ua.validate(folder, samples=SAMPLES)


def test_other_laws_than_the_folder_s_are_refused(user_folder: tuple[Path, Path]) -> None:
    model_file, folder = user_folder
    model = ua.load(model_file)
    other = ua.controller(model, "lqr", set_point=[0.1, 1.5707963267948966])
    with pytest.raises(ModelError, match=r"inputs_hash = .*not generated from these inputs.*fix: regenerate"):
        ua.validate(folder, [other], samples=SAMPLES)


def test_a_model_built_in_code_needs_to_be_given(tmp_path: Path) -> None:
    from underact.derive.cache import load_model

    model = load_model(get("acrobot"))  # no origin: built in code
    ua.generate(model, None, tmp_path / "acro")
    with pytest.raises(ModelError, match=r"built in code.*fix: pass the model"):
        ua.validate(tmp_path / "acro", samples=SAMPLES)
    assert ua.validate(tmp_path / "acro", model=model, precision="double", samples=SAMPLES).passed


def test_what_is_not_a_generated_folder_gets_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(ModelError, match=r"not a generated folder: it has no manifest\.json"):
        ua.validate(tmp_path)
    (tmp_path / "manifest.json").write_text('{"model": "x"}')
    with pytest.raises(ModelError, match=r"manifest\.json: not a manifest written by underact generate"):
        ua.validate(tmp_path)
    (tmp_path / "manifest.json").write_bytes(b"\xff\xfe not json")
    with pytest.raises(ModelError, match="unreadable manifest"):
        ua.validate(tmp_path)
    with pytest.raises(ModelError, match="no such folder"):
        ua.validate(tmp_path / "absent")


def _validate_cli(*args: str) -> subprocess.CompletedProcess[str]:
    cmd = [sys.executable, "-m", "underact.verify.cli", "validate", *args]
    return subprocess.run(cmd, capture_output=True, text=True, check=False)


@pytest.mark.slow
def test_the_command_line_judges_a_folder(user_folder: tuple[Path, Path], tmp_path: Path) -> None:
    _, folder = user_folder
    ok = _validate_cli("--folder", str(folder), "--samples", "2000")
    assert ok.returncode == 0, ok.stderr
    assert f"the folder {folder}" in ok.stdout and "user_cart_pendulum_lqr_step" in ok.stdout
    bad = _validate_cli("--folder", str(tmp_path / "nothing"))
    assert bad.returncode == 2 and "no such folder" in bad.stderr and "Traceback" not in bad.stderr


def test_the_command_line_with_the_model_keeps_the_folder_s_own_laws(tmp_path: Path) -> None:
    """MODEL given beside --folder (no --controller): the laws are still the manifest's, here an LQR at a set
    point none of the file's names."""
    model_file = CORPUS / "cart_pendulum.toml"
    model = ua.load(model_file)
    ua.generate(model, [ua.controller(model, "lqr", set_point=[0.2, 1.5707963267948966])], tmp_path / "c")
    ok = _validate_cli(str(model_file), "--folder", str(tmp_path / "c"), "--samples", "2000", "--precision", "double")
    assert ok.returncode == 0, ok.stderr


def test_a_law_built_from_settings_is_rebuilt_from_them(tmp_path: Path) -> None:
    """``generate --controller asmc --setting …`` on a model file: the manifest records the settings, and the
    folder validates from them (the adaptive sliding-mode step against its long-double reference)."""
    folder = tmp_path / "c"
    cmd = [sys.executable, "-m", "underact.verify.cli", "generate", str(CORPUS / "acrobot.toml"), "--out", str(folder)]
    settings = ["--controller", "asmc", "--setting", "gains.k_s=3.0", "--setting", "r_weight=100"]
    done = subprocess.run([*cmd, *settings], capture_output=True, text=True, check=False)
    assert done.returncode == 0, done.stderr
    report = ua.validate(folder, samples=SAMPLES)
    assert report.passed, report
    (step,) = [f for f in report.functions if f.name.endswith("_asmc_step")]
    assert step.passed
    manifest = json.loads((folder / "manifest.json").read_text())
    asked = manifest["controllers"]["asmc"]["request"]
    assert asked == {"controller": "asmc", "set_point": None, "settings": {"gains": {"k_s": 3.0}, "r_weight": 100}}
