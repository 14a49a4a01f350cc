"""The docs a newcomer reads point at files that exist and at the layers the code enforces."""

import re
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "ftismc_drake"


def test_architecture_page_names_the_enforced_layers_in_order():
    layers = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["importlinter"]["contracts"][0]["layers"]
    names = [name.replace("ftismc_drake.", "") for layer in layers for name in layer.split(" | ")]
    text = (ROOT / "docs" / "architecture.md").read_text()
    stated = re.search(r"`(cli > [^`]+)`", text).group(1)
    assert re.split(r" > | \| ", stated) == names
    for name in names:
        assert f"**`{name}/`**" in text, f"docs/architecture.md does not describe {name}/"
    assert "## Controller contract" in text


def test_every_file_the_architecture_page_names_exists():
    text = (ROOT / "docs" / "architecture.md").read_text()
    files = {p.relative_to(ROOT).as_posix() for p in ROOT.rglob("*") if p.is_file() and ".git" not in p.parts}
    named = set(re.findall(r"`([\w/.]+\.(?:py|sdf|yaml|toml|md))`", text))
    # A name is a path from the repository root, or from a folder the page is describing.
    missing = sorted(n for n in named if not any(f == n or f.endswith("/" + n) for f in files))
    assert not missing, f"docs/architecture.md names files that do not exist: {missing}"


def test_readme_layout_lists_every_package_folder():
    text = (ROOT / "README.md").read_text()
    layout = text[text.index("## Layout"):]
    folders = sorted(p.name for p in PACKAGE.iterdir() if p.is_dir() and not p.name.startswith("__"))
    missing = [f for f in folders if f"  {f}/" not in layout]
    assert not missing, f"README's Layout section does not list ftismc_drake/{missing}"
    assert "docs/architecture.md" in layout


def test_no_doc_cites_files_outside_the_repository():
    texts = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md")), *sorted(PACKAGE.rglob("*.py"))]
    cited = [(p.relative_to(ROOT), word) for p in texts for word in ("DESIGN.md", "STYLE.md", "/shared/")
             if word in p.read_text()]
    assert not cited, cited
