"""Every network's layer shapes against the `shapes` blocks of docs/model.md."""
import re
from pathlib import Path

import pytest

torch = pytest.importorskip("torch")
import gaitcast  # noqa: E402,F401
from gaitcast.training.models import build_model  # noqa: E402
from gaitcast.training.models.timing import TimingPredictor  # noqa: E402

DOC = Path(__file__).resolve().parents[2] / "docs" / "model.md"
BLOCK = re.compile(r"```shapes (\w+) (\d+)x(\d+)\n(.*?)```", re.S)


def blocks():
    text = DOC.read_text()
    out = [(m.group(1), int(m.group(2)), int(m.group(3)), m.group(4)) for m in BLOCK.finditer(text)]
    assert out, "docs/model.md has no ```shapes blocks"
    return out


def parse_shape(text: str, B: int) -> tuple:
    dims = text.strip().strip("()").split(",")
    out = []
    for d in dims:
        expr = d.strip().replace("B", str(B))
        assert re.fullmatch(r"[0-9*+\- ]+", expr), f"bad shape expression {d!r}"
        out.append(int(eval(expr)))  # digits and * + - only (checked above)
    return tuple(out)


def observed(model, C, L, B=2):
    seen, hooks = {}, []
    for name, mod in model.named_modules():
        if name:
            def hook(m, inp, out, name=name):
                o = out[0] if isinstance(out, tuple) else out
                if isinstance(o, torch.Tensor):
                    seen.setdefault(name, tuple(o.shape))
            hooks.append(mod.register_forward_hook(hook))
    model.eval()
    with torch.no_grad():
        model(torch.randn(B, C, L))
    for h in hooks:
        h.remove()
    return seen


@pytest.mark.parametrize("name,C,L,body", blocks(), ids=lambda v: str(v)[:12])
def test_layer_shapes_match_docs(name, C, L, body):
    model = TimingPredictor(C, L) if name == "timing" else build_model(name, C, L)
    seen = observed(model, C, L, B=3)
    lines = [ln.split(None, 1) for ln in body.strip().splitlines() if ln.strip()]
    assert lines
    for layer, shape in lines:
        assert layer in seen, f"{name}: docs/model.md names layer {layer!r}, the network has none"
        assert seen[layer] == parse_shape(shape, 3), f"{name}.{layer}: network {seen[layer]} vs docs {shape}"


def test_every_model_has_a_documented_block():
    names = {b[0] for b in blocks()}
    for n in ("proposed", "timing", "stcnn", "lstm", "tcn", "transformer", "timesnet", "envelope"):
        assert n in names


def test_table_one_reading_6016_features():
    m = build_model("proposed", 8, 1200)
    assert m.encoder.out_features == 16 * 47 * 8 == 6016
