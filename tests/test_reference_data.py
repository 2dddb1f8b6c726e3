"""Reference data lives in the repository (issue 24, Deliver 8): what tests and documented commands read is in
reference/, and no example points outside the checkout."""

import re
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "workflows").rglob("*.md")), *sorted((ROOT / "workflows").rglob("*.toml")),
        *sorted((ROOT / "workflows").rglob("*.py")), *sorted((ROOT / "postproc").rglob("*.py")),
        *sorted(p for p in (ROOT / "tests").rglob("*.py") if p.name != Path(__file__).name)]


def test_martin_moyce_csv_and_its_source_are_in_the_repository():
    d = ROOT / "reference" / "martin_moyce_1952"
    mm = np.loadtxt(d / "mm1952_n2_2_a2.25in.csv", delimiter=",", skiprows=1)
    assert mm.shape == (15, 2) and mm[0, 1] >= 1.0 and np.all(np.diff(mm[:, 0]) > 0)
    assert "doi:10.1098/rsta.1952.0006" in (d / "SOURCE.md").read_text()
    assert "SOURCE.md" in (ROOT / "reference" / "README.md").read_text()


def test_no_example_or_test_reads_outside_the_checkout():
    for f in DOCS:
        text = f.read_text()
        assert "shared/reference" not in text, f
        for path in re.findall(r"--ref-csv\s+([\w./-]+\.csv)", text):
            assert (ROOT / path.rstrip("\\")).is_file(), (f, path)


def test_documented_commands_are_complete():
    """No `python postproc/x.py ...` placeholder, every script a README runs exists, and no document cites a
    file that is not in the repository (workflows/README.md cited DESIGN.md)."""
    for f in (ROOT / "README.md", ROOT / "workflows" / "README.md"):
        text = f.read_text()
        assert not re.search(r"^\s*python \S+ \.\.\.", text, re.M), f
        for script in re.findall(r"^\s*python ((?:postproc|workflows)/\S+\.py)", text, re.M):
            assert (ROOT / script).is_file(), (f, script)
        for cited in set(re.findall(r"\b([A-Z]+\.md)\b", text)):
            assert list(ROOT.rglob(cited)), (f, cited)


def test_the_contract_checker_copy_matches_the_shared_one():
    """tests/contract/check_run.py lets a clone without ../shared run the contract tests; it must be the shared
    checker unchanged wherever that one is beside the checkout."""
    copy = ROOT / "tests" / "contract" / "check_run.py"
    assert copy.is_file()
    shared = ROOT.parent / "shared" / "tools" / "check_run.py"
    if shared.is_file():
        assert copy.read_bytes() == shared.read_bytes(), "tests/contract/check_run.py differs from ../shared"
