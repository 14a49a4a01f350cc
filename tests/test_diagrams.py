"""The committed diagram drawings (diagrams/*.dot and *.svg) show what the code builds now."""

import importlib.util
from pathlib import Path

DIAGRAMS = Path(__file__).resolve().parents[1] / "diagrams"


def load_render_all():
    spec = importlib.util.spec_from_file_location("render_all", DIAGRAMS / "render_all.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


render_all = load_render_all()


def test_every_committed_drawing_is_the_diagram_the_code_builds():
    problems = render_all.check()
    assert not problems, "\n".join(problems + [render_all.REDRAW])


def test_a_changed_diagram_is_reported_stale(tmp_path):
    script = DIAGRAMS / render_all.FAMILIES[0]
    (dot_path, built), *_ = render_all.built_drawings(script).items()
    copy = tmp_path / dot_path.name
    committed = dot_path.read_text()
    copy.write_text(committed)
    copy.with_suffix(".svg").write_text(dot_path.with_suffix(".svg").read_text())
    render_all.HERE = tmp_path.parent  # messages name the file relative to this folder's parent
    try:
        assert render_all.stale(copy, built) is None
        # A system added to the loop: one more node wired into an existing one.
        extra = built.replace("}\n", 's999 [shape=none, border=0, label=<\n<B>Adder</B><BR/>\nname=new\n>];\n'
                                     "s999:y0:e -> s2:u1:w\n}\n", 1)
        assert "differs" in render_all.stale(copy, extra)
        # A .dot redrawn without its SVG.
        copy.with_suffix(".svg").write_text(copy.with_suffix(".svg").read_text().replace("sha256 ", "sha256 0", 1))
        assert "was not drawn from" in render_all.stale(copy, built)
    finally:
        render_all.HERE = DIAGRAMS


def test_structure_ignores_unconnected_ports_of_drakes_systems_but_not_wires():
    script = DIAGRAMS / render_all.FAMILIES[0]
    built = next(iter(render_all.built_drawings(script).values()))
    # Drake 1.58's MultibodyPlant (s2) has ports that 1.51's lacks, none wired here: renaming an
    # unwired one stands for that.
    unwired = next(k for k in range(40) if f'<TD PORT="y{k}"' in built and f"s2:y{k}:" not in built)
    renamed = built.replace(f'<TD PORT="y{unwired}" BORDER="1" >', f'<TD PORT="y{unwired}" BORDER="1" >new_', 1)
    assert renamed != built and render_all.structure(renamed) == render_all.structure(built)
    rewired = built.replace("s2:y2:e -> s4:u0:w", "s2:y1:e -> s4:u0:w", 1)
    assert rewired != built and render_all.structure(rewired) != render_all.structure(built)
