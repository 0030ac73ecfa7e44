"""The last-metre campaign (issue 17): every controller with each effect on and off, and the
variant grid that the summary, its figure and the report show."""

from __future__ import annotations

import importlib
import json
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from softlanding.montecarlo import load_adapter, load_campaign, make_campaign
from softlanding.montecarlo import quadrotor as mq
from softlanding.montecarlo.runner import read_runs, run_campaign
from softlanding.quadrotor.closed_loop import TOUCHDOWN
from softlanding.quadrotor.config import QuadrotorConfig

# A toy vehicle whose variants form a grid (drop / braked) x (calm / calm_gusty); the column
# names overlap as prefixes (drop_calm_... and drop_calm_gusty_...), and calm_gusty always
# lands hard, so the grid's cells differ.
GRID_MODULE = "mc_grid_probe_vehicle"
GRID_SOURCE = '''
import dataclasses
import jax.numpy as jnp
from softlanding.montecarlo.toy import ADAPTER as TOY, build as toy_build

ROWS, COLS = ("drop", "braked"), ("calm", "calm_gusty")


def build(cfg):
    f = toy_build(cfg)

    def g(s, k):
        out = f(s, k)
        res = {}
        for col, x in out.items():
            v, base = col.split("_", 1)
            res[f"{v}_calm_{base}"] = x
            res[f"{v}_calm_gusty_{base}"] = jnp.ones_like(x) if base == "status" else x
        return res

    return g


GRID = dataclasses.replace(
    TOY, name="toy_grid", build=build,
    variants=tuple(f"{r}_{c}" for r in ROWS for c in COLS),
    variant_grid=(ROWS, COLS), variant_grid_labels={"calm": "no gusts", "calm_gusty": "gusts"},
)
'''


@pytest.fixture
def grid_ref(tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(tmp_path))
    (tmp_path / f"{GRID_MODULE}.py").write_text(GRID_SOURCE)
    sys.modules.pop(GRID_MODULE, None)
    importlib.invalidate_caches()
    yield f"{GRID_MODULE}:GRID"
    sys.modules.pop(GRID_MODULE, None)


def test_grid_summary_markdown_figure_and_report(tmp_path, grid_ref):
    from softlanding.report import write_html_report

    adapter = load_adapter(grid_ref)
    # columns whose variants are prefixes of each other are split on the longest one
    assert adapter.split_column("drop_calm_gusty_t_f_s") == ("drop_calm_gusty", "t_f_s")
    assert adapter.split_column("drop_calm_t_f_s") == ("drop_calm", "t_f_s")
    assert adapter.column_dtype("braked_calm_gusty_status") == "int32"
    cfg, _ = load_campaign(adapter, None, ["runs=40", "chunk_size=20", "seed=4"])
    out = tmp_path / "grid"
    run_campaign(make_campaign(grid_ref, cfg), out, progress=False)
    s = json.loads((out / "summary.json").read_text())
    grid = s["variant_grid"]
    assert grid["rows"] == ["drop", "braked"] and grid["columns"] == ["calm", "calm_gusty"]
    by = s["success_rate_by_variant"]
    for i, r in enumerate(grid["rows"]):
        for j, c in enumerate(grid["columns"]):
            assert grid["success_rate"][i][j] == by[f"{r}_{c}"]
    assert by["drop_calm_gusty"] == 0.0 and by["braked_calm"] > 0.1  # the cells differ
    # the table's own success columns agree with the grid
    df = read_runs(out)
    assert df["success_braked_calm"].mean() == by["braked_calm"]
    assert "drop_calm_gusty_t_f_s" in s["percentiles"] and "drop_calm_t_f_s" in s["percentiles"]
    md = (out / "summary.md").read_text()
    assert "| | `calm` | `calm_gusty` |" in md
    assert f"| braked | {100 * by['braked_calm']:.1f} | 0.0 |" in md
    assert "- `calm_gusty`: gusts" in md
    assert (out / "figures" / "success_by_variant.png").stat().st_size > 5000
    html = write_html_report(out).read_text()
    assert "Success rate of every controller on every plant case" in html
    assert "<code>calm_gusty</code>: gusts" in html


def test_a_grid_must_name_every_variant_once():
    toy = load_adapter("toy")
    import dataclasses

    with pytest.raises(ValueError, match="variant_grid"):
        dataclasses.replace(toy, variant_grid=(("drop",), ("x",)))
    ok = dataclasses.replace(
        toy, variants=("a_x", "a_y"), variant_grid=(("a",), ("x", "y"))
    )
    assert ok.variant_grid == (("a",), ("x", "y"))


def test_last_metre_adapter_is_every_controller_on_every_case():
    lm = load_adapter("quadrotor_last_metre")
    rows, cols = lm.variant_grid
    assert rows == ("adaptive", "di", "pid")
    assert cols == ("report", "gear", "ge", "dryden", "all")
    assert len(lm.variants) == 15 and set(lm.variant_grid_labels) == set(cols)
    for v in lm.variants:
        assert lm.split_column(f"{v}_touchdown_tilt_deg") == (v, "touchdown_tilt_deg")
    with pytest.raises(ValueError, match="unknown last-metre case"):
        mq.build_last_metre(QuadrotorConfig(), cases=("gear", "deck"))
    # the case configs: gear on/off, the ground-effect model, Dryden replacing the GM gusts
    cfg = QuadrotorConfig(disturbance={"gust_sigma_mps": 0.3})
    c = mq._last_metre_config(cfg, True, True, "dryden")
    assert c.landing_gear.enabled and c.ground_effect.model == mq.LAST_METRE_GE_MODEL
    assert c.turbulence.model == "dryden" and c.turbulence.w20_mps == mq.LAST_METRE_W20_MPS
    assert c.disturbance.gust_sigma_mps == 0.0
    c = mq._last_metre_config(cfg, False, False, "gauss_markov")
    assert not c.landing_gear.enabled and c.ground_effect.model == "none"
    assert c.disturbance.gust_sigma_mps == 0.3
    # a nominal config that chooses its own model and intensity keeps them
    own = QuadrotorConfig(
        ground_effect={"model": "cheeseman_bennett"}, turbulence={"model": "dryden", "w20_mps": 3.0}
    )
    c = mq._last_metre_config(own, True, True, "dryden")
    assert c.ground_effect.model == "cheeseman_bennett" and c.turbulence.w20_mps == 3.0


def test_ground_effect_on_and_off_in_one_program():
    # PID, landing gear with the ground effect off and on: one compiled program mapped over
    # the two cases; the ground cushion lowers the touchdown speed of every dispersed run
    cfg = QuadrotorConfig(simulation={"rate_hz": 200.0})
    f = jax.jit(mq.build_last_metre(cfg, controllers=("pid",), cases=("gear", "ge")))
    lm = load_adapter("quadrotor_last_metre")
    nom = mq.nominal(cfg)
    rng = np.random.default_rng(0)
    b = 2
    s = {k: jnp.full((b,), v) for k, v in nom.items()}
    s["mass_kg"] = jnp.asarray(nom["mass_kg"] * (1.0 + 0.02 * rng.standard_normal(b)))
    s["wind_x_mps"] = jnp.asarray([0.0, 1.0])
    out = f(s, jax.random.split(jax.random.key(1), b))
    want = {f"pid_{k}_{o.name}" for k in ("gear", "ge") for o in lm.outcomes}
    assert set(out) == want
    for k in ("gear", "ge"):
        assert np.all(np.asarray(out[f"pid_{k}_status"]) == TOUCHDOWN), k
    v_gear = np.asarray(out["pid_gear_touchdown_vertical_speed_mps"])
    v_ge = np.asarray(out["pid_ge_touchdown_vertical_speed_mps"])
    assert np.all(v_ge < v_gear), (v_ge, v_gear)
    assert np.all(np.asarray(out["pid_ge_position_rms_error_m"]) > 0.0)
