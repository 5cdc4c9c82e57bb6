"""The composition example of docs/method.md runs as written (the README carries the same snippet)."""

import re
from pathlib import Path

DOC = Path(__file__).resolve().parents[1] / "docs" / "method.md"
README = DOC.parents[1] / "README.md"


def test_composition_example_runs(capsys):
    blocks = re.findall(r"```python\n(.*?)```", DOC.read_text(), flags=re.S)
    assert len(blocks) == 1
    namespace: dict = {}
    exec(compile(blocks[0], str(DOC), "exec"), namespace)
    printed = capsys.readouterr().out
    assert "mu bootstrapped" in printed and "of the online rows" in printed
    loss, batch = namespace["loss"], namespace["batch"]
    assert batch["is_demo"].sum() == 128 and batch["td_error"].shape == (256,)
    assert not any(p is q for p in loss.parameters() for q in namespace["reference"].parameters())


def test_readme_carries_the_same_example():
    snippet = re.findall(r"```python\n(.*?)```", DOC.read_text(), flags=re.S)[0]
    assert snippet in README.read_text()
