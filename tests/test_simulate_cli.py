"""`bouncelab simulate` and model.simulate.simulate_scene.

Physics claims at reduced size (fixed seeds): sigma_r of Eq. (10) (dV = 0.01 m/s) of
dumbbells with L/R̃ = 0.02 rises towards small V and lies in 1e-3 … 5e-3 at
0.15–0.3 m/s (seed paper Fig. 9; at V ~ 1 m/s it is ~4e-4, see README); L/R̃ = 0.01
scatters less than 0.02; L/R̃ = 0 is a sphere (eps = eps_n to 1e-14).
"""

import numpy as np
import pandas as pd
import pytest

from bouncelab.cli import main
from bouncelab.errors import SceneError
from bouncelab.scene import validate_scene
from model.cor import beta_from_material, pade14_scalar
from model.simulate import COLUMNS, simulate_scene
from model.stats import sigma_r

ISSUE_EXAMPLE = """
[ball]
radius_m = 0.003
mass_kg = 0.0009        # or density_kgpm3
beta = 0.0467           # or a [material] table from which beta follows
[roughness]             # optional
n_asperities = 3000000
asperity_radius_m = 3e-6
model = "explicit"      # or "statistical"
[eccentricity]          # optional: a dumbbell of two spheres
L_over_R = 0.02
[air]                   # optional: air drag
density_kgpm3 = 1.2
[drop]
height_m = [0.09, 0.10] # uniform in this range
count = 100             # drops
v_min_mps = 0.1         # stop a drop below this rebound speed
"""

SPHERE = """
[ball]
radius_m = 0.003
mass_kg = 0.0009
[drop]
height_m = [0.09, 0.10]
count = 5
horizontal_spread_m = 0.01
"""


def _scene(**sections):
    raw = {
        "ball": {"radius_m": 0.003, "mass_kg": 0.0009},
        "drop": {"height_m": [0.09, 0.10], "count": 20},
    }
    for k, v in sections.items():
        raw[k] = {**raw.get(k, {}), **v}
    return validate_scene(raw)


def test_issue_example_scene_runs_as_is(tmp_path, capsys):
    path = tmp_path / "scene.toml"
    path.write_text(ISSUE_EXAMPLE)
    out = tmp_path / "impacts.csv"
    assert main(["simulate", str(path), "--out", str(out), "--seed", "3", "--quiet"]) == 0
    df = pd.read_csv(out)
    for col in COLUMNS:
        assert col in df.columns
    assert df["sequence"].nunique() == 100
    assert (df.groupby("sequence")["i"].min() == 1).all()
    assert set(df["part"]) <= {0, 1}
    assert (df["asperity"] >= 0).mean() > 0.99  # rough contacts on the explicit asperities
    assert np.all(np.diff(df["t_s"].to_numpy())[np.diff(df["sequence"].to_numpy()) == 0] > 0)
    err = capsys.readouterr().err
    assert "impacts of 100 drops of a dumbbell" in err


def test_sphere_scene_csv_and_reproducible_seed(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(SPHERE)
    a, b, c = (tmp_path / f"{n}.csv" for n in "abc")
    assert main(["simulate", str(path), "--out", str(a), "--seed", "7", "--quiet"]) == 0
    assert main(["simulate", str(path), "--out", str(b), "--seed", "7", "--quiet"]) == 0
    assert main(["simulate", str(path), "--out", str(c), "--seed", "8", "--quiet"]) == 0
    assert a.read_bytes() == b.read_bytes()
    assert a.read_bytes() != c.read_bytes()
    df = pd.read_csv(a)
    # a perfect sphere: eps = eps_n(V) exactly, the contact under the release point
    assert np.allclose(df["eps"], [pade14_scalar(v, 0.0467) for v in df["V_mps"]], rtol=1e-13)
    r = np.hypot(df["x_m"], df["y_m"])
    assert r.max() <= 0.01 and r.std() > 0
    assert (df.groupby("sequence")[["x_m", "y_m"]].nunique() == 1).all().all()


@pytest.mark.parametrize(
    "text, message",
    [
        (
            SPHERE.replace("mass_kg = 0.0009", "mass_kg = 0.0009\ndensity_kgpm3 = 7800.0"),
            "exactly one of mass_kg or density_kgpm3",
        ),
        (SPHERE.replace("mass_kg = 0.0009", ""), "exactly one of mass_kg or density_kgpm3"),
        (SPHERE.replace("radius_m = 0.003", "radius_m = -0.003"), "[ball] radius_m: must be > 0"),
        (SPHERE + "[eccentricity]\nL_over_R = 1.5\n", "[eccentricity] L_over_R: must be < 1"),
        (SPHERE + "[wear]\nbeta_rate_per_impact = -1.0\n", "beta_rate_per_impact"),
        (SPHERE.split("[drop]")[0], "[drop] section is missing"),
        (SPHERE + "[material]\nyoungs_modulus_Pa = 2e11\npoisson_ratio = 0.3\n", "dissipative_A_s"),
        ("[ball\n", "not valid TOML"),
    ],
)
def test_bad_scenes_give_one_line_errors(tmp_path, capsys, text, message):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    out = tmp_path / "o.csv"
    assert main(["simulate", str(path), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err
    assert not out.exists()


def test_missing_scene_file(tmp_path, capsys):
    assert main(["simulate", str(tmp_path / "nope.toml"), "--out", str(tmp_path / "o.csv")]) == 2
    assert "no such file" in capsys.readouterr().err


def test_beta_from_material_and_wear():
    mat = {"youngs_modulus_Pa": 2e11, "poisson_ratio": 0.3, "dissipative_A_s": 1e-7}
    df = simulate_scene(
        _scene(material=mat, wear={"beta_rate_per_impact": 1e-3}, drop={"count": 2}), rng=1
    )
    b0 = beta_from_material(
        radius_m=0.003,
        mass_kg=0.0009,
        youngs_modulus_Pa=2e11,
        poisson_ratio=0.3,
        dissipative_A_s=1e-7,
    )
    n = np.arange(len(df))
    assert np.allclose(df["beta"], b0 * (1 + 1e-3 * n), rtol=1e-14)
    ref = [pade14_scalar(v, b) for v, b in zip(df["Vn_mps"], df["beta"], strict=True)]
    assert np.allclose(df["eps_n"], ref, rtol=1e-14)


def test_density_sets_the_dumbbell_mass_from_the_union_volume():
    from model.bodies import Dumbbell

    sc = validate_scene(
        {
            "ball": {"radius_m": 0.003, "density_kgpm3": 7800.0},
            "eccentricity": {"L_over_R": 0.5},
            "drop": {"height_m": 0.1},
        }
    )
    df = simulate_scene(sc, rng=1)
    d = Dumbbell(0.003, L_over_R=0.5, density_kgpm3=7800.0)
    # impulse of the first impact: P_z = M (V + V')
    row = df.iloc[0]
    assert row["impulse_Ns"] == pytest.approx(
        d.mass_kg * (row["V_mps"] + row["Vpost_mps"]), rel=1e-12
    )


def test_air_drag_slows_the_first_impact():
    a = simulate_scene(_scene(drop={"count": 3, "height_m": 0.5}), rng=4)
    b = simulate_scene(_scene(drop={"count": 3, "height_m": 0.5}, air={}), rng=4)
    V0 = np.sqrt(2 * 9.81 * 0.5)
    assert np.allclose(a.groupby("sequence")["V_mps"].first(), V0, rtol=1e-13)
    Vd = b.groupby("sequence")["V_mps"].first()
    assert np.all(Vd < V0 * (1 - 1e-3))  # quadratic drag: ~ k2 H ~ 0.4 % slower
    assert np.all(Vd > V0 * (1 - 1e-2))


def test_vanishing_eccentricity_is_a_sphere():
    df = simulate_scene(_scene(eccentricity={"L_over_R": 0.0}, drop={"count": 5}), rng=5)
    assert np.max(np.abs(df["eps"] - df["eps_n"])) < 1e-14


def test_dumbbell_scatter_matches_fig9_at_reduced_size():
    """sigma_r (Eq. (10)) rises towards small V; L/R̃ = 0.02 scatters more than 0.01."""
    grid = [0.15, 0.3, 0.9]
    s = {}
    for q in (0.01, 0.02):
        df = simulate_scene(_scene(eccentricity={"L_over_R": q}, drop={"count": 150}), rng=11)
        tab = sigma_r(df["V_mps"], df["eps"], dV_mps=0.01, V_grid=grid)
        assert (tab["n"] >= 50).all()
        s[q] = tab["sigma_r"].to_numpy()
        assert s[q][0] > 2 * s[q][2]  # rising towards small V
    assert np.all(s[0.02] > 2 * s[0.01])
    assert 1e-3 < s[0.02][0] < 5e-3 and 1e-3 < s[0.02][1] < 5e-3


def test_statistical_rough_sphere_runs_and_scatters():
    df = simulate_scene(
        _scene(
            roughness={
                "n_asperities": 3_000_000,
                "asperity_radius_m": 3e-6,
                "model": "statistical",
            },
            drop={"count": 10},
        ),
        rng=6,
    )
    assert (df["part"] == 0).all()
    assert df["eps"].std() > 1e-4
    assert np.all(np.isfinite(df["eps"]))


def test_bad_scene_values_are_scene_errors():
    sc = _scene()
    sc["ball"]["density_kgpm3"] = 7800.0
    with pytest.raises(SceneError, match="exactly one"):
        simulate_scene(sc, rng=1)


@pytest.mark.parametrize(
    "extra, names",
    [
        ("", ("fig5_eps_vs_V.png", "fig6_sigma_r.png")),
        ("[eccentricity]\nL_over_R = 0.1\n", ("fig8_eps_vs_V.png", "fig9_sigma_r.png")),
        (
            "[roughness]\nn_asperities = 100000\nasperity_radius_m = 3e-6\n",
            ("fig5_eps_vs_V.png", "fig6_sigma_r.png", "fig11_eps_histograms.png"),
        ),
    ],
)
def test_plot_writes_the_figures_of_the_particle_type(tmp_path, extra, names):
    path = tmp_path / "s.toml"
    path.write_text(SPHERE + extra)
    figs = tmp_path / "figs"
    assert (
        main(
            [
                "simulate",
                str(path),
                "--out",
                str(tmp_path / "o.csv"),
                "--plot",
                str(figs),
                "--quiet",
            ]
        )
        == 0
    )
    for name in names:
        assert (figs / name).stat().st_size > 1000


def test_absurd_density_is_rejected():
    with pytest.raises(SceneError, match="mean density"):
        simulate_scene(_scene(ball={"mass_kg": 1e-12}), rng=1)
    with pytest.raises(SceneError, match="mean density"):
        simulate_scene(_scene(ball={"mass_kg": 1e6}), rng=1)


def test_very_light_ball_in_air_terminates_below_terminal_speed():
    """Strong drag: the RK4 step shrinks (stability); the fall approaches v_terminal."""
    from model.drag import drag_constants

    sc = validate_scene(
        {
            "ball": {"radius_m": 0.003, "density_kgpm3": 2.0},
            "air": {},
            "drop": {"count": 2, "height_m": 1.0},
        }
    )
    df = simulate_scene(sc, rng=2)
    m = 2.0 * 4 / 3 * np.pi * 0.003**3
    k1, k2 = drag_constants(mass_kg=m, radius_m=0.003)
    v_t = 2 * 9.81 / (k1 + np.sqrt(k1 * k1 + 4 * k2 * 9.81))
    V1 = df.groupby("sequence")["V_mps"].first().to_numpy()
    assert np.all(V1 < v_t) and np.all(V1 > 0.99 * v_t)
    assert np.all(np.isfinite(df["eps"]))


@pytest.mark.parametrize("contact", ["paper", "frictionless", "rough"])
def test_contact_law_from_the_scene(tmp_path, capsys, contact):
    """[ball] contact chooses the law; the default is "paper" bit for bit; the CLI reports
    the energy change of the law on stderr."""
    ecc = {"eccentricity": {"L_over_R": 0.1}}
    df = simulate_scene(_scene(ball={"contact": contact}, **ecc), rng=4)
    assert df.attrs["contact"] == contact
    dT = df["dT_J"].to_numpy()
    assert dT.shape == (len(df),) and np.all(np.isfinite(dT))
    if contact == "paper":
        default = simulate_scene(_scene(**ecc), rng=4)
        pd.testing.assert_frame_equal(df, default, check_exact=True)
    else:
        assert not np.array_equal(df["eps"], simulate_scene(_scene(**ecc), rng=4)["eps"])
    path = tmp_path / "s.toml"
    path.write_text(SPHERE.replace("[drop]", f'contact = "{contact}"\n[drop]'))
    assert main(["simulate", str(path), "--out", str(tmp_path / "o.csv"), "--quiet"]) == 0
    assert f"contact law {contact}: kinetic energy change" in capsys.readouterr().err


def test_bad_contact_law_is_a_one_line_error(tmp_path, capsys):
    path = tmp_path / "s.toml"
    path.write_text(SPHERE.replace("[drop]", 'contact = "sticky"\n[drop]'))
    assert main(["simulate", str(path), "--out", str(tmp_path / "o.csv")]) != 0
    err = capsys.readouterr().err.strip()
    assert "[ball] contact: must be one of paper, frictionless, rough" in err
    assert len(err.splitlines()) == 1
