"""The figures the README quotes are the figures in benchmarks/results/, so that the two cannot disagree.

Each claim is a README sentence with its numbers left as fields; the fields are
read from the generated file it cites and formatted as the README rounds them,
and the sentence so filled must appear in the README (whitespace aside). A
regenerated result that moves a rounded figure fails here until the README
says the new one.
"""

import os
import re
from decimal import ROUND_HALF_UP, Decimal

import pytest

ROOT = os.path.join(os.path.dirname(__file__), "..")
RESULTS = os.path.join(ROOT, "benchmarks", "results")


def read(*parts):
    with open(os.path.join(ROOT, *parts), encoding="utf-8") as f:
        return f.read()


def squeeze(text):
    return re.sub(r"\s+", " ", text)


def table_rows(text, header_start):
    """The rows of the markdown table whose header line starts with header_start, as lists of cells."""
    lines = text.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith(header_start))
    rows = []
    for line in lines[start + 2:]:
        if not line.startswith("|"):
            break
        rows.append([cell.strip() for cell in line.strip().strip("|").split("|")])
    return rows


def half_up(value, places):
    """value rounded as a reader rounds the figure the file prints (5.85 -> 5.9), not as its binary float does."""
    return str(Decimal(str(value)).quantize(Decimal(1).scaleb(-places), rounding=ROUND_HALF_UP))


def report_targets():
    """'The figures to reach' of REPORT.md: figure -> measured change in %."""
    return {row[0]: float(row[2].rstrip("%")) for row in table_rows(read("benchmarks", "results", "REPORT.md"), "| figure |")}


def report_time_per_sample(technique):
    """REPORT.md's time per camera sample of technique against equiangular, scene -> ratio."""
    text = read("benchmarks", "results", "REPORT.md")
    line = next(ln for ln in text.splitlines() if ln.startswith(f"Time per camera sample of `{technique}` against `equiangular`"))
    return {scene: float(x) for scene, x in re.findall(r"(\w+) ([0-9.]+)x", line.split(":", 1)[1])}


def sampling_cost(technique):
    """sampling.md's direct-kernel cost of technique, x equiangular."""
    rows = table_rows(read("benchmarks", "results", "sampling.md"), "| technique | notation |")
    return float(next(r for r in rows if r[0] == f"`{technique}`")[3])


def fitted_default():
    """fitted.md: the default piece count's row and the battery's description."""
    text = read("benchmarks", "results", "fitted.md")
    row = next(r for r in table_rows(text, "| pieces |") if r[0].endswith("(default)"))
    battery = re.search(r"(\d+) lit configurations, sigma_t D from ([0-9.]+) to ([0-9.]+), g from -([0-9.]+) to ([0-9.]+)", text)
    # the figures where the fit is built, and how many configurations take N alone
    return {"pieces": row[0].split()[0], "median": float(row[3]), "p90": float(row[4]), "n_alone": int(row[6]), "battery": battery.groups()}


def paper_reductions():
    t = report_targets()
    paper = [t[k] for k in t if k.startswith(("N vs", "T_T*N vs", "B_T(T_rho*N) vs"))]
    slides = [int(m) for k in t for m in re.findall(r"slides: -(\d+)%", k)]
    best = [t[k] for k in t if k.startswith("best technique (`fitted_product`) vs equi-angular")]
    return (
        "cut equi-angular's SMAPE by {}% to {}% in its two settings (the slides report {}% to {}%), and "
        "`fitted_product`, a technique of our own that samples the whole product, by {}% to {}% on the lamp scenes"
    ).format(*(half_up(-x, 0) for x in (max(paper), min(paper))), min(slides), max(slides), *(half_up(-x, 0) for x in (max(best), min(best))))


def fitted_against_the_papers_best():
    t = report_targets()

    def against(scene):
        return -next(v for k, v in t.items() if k.startswith("`fitted_product` vs the paper") and k.endswith(" on " + scene))

    far = [against(s) for s in ("anisotropic_fog", "unseen_lamp_g09", "distant_cloud")]
    return (
        "below the paper's best technique's on every scene of the report: by {}% to {}% on the g = 0.9 stages "
        "and on the distant-light scene, by {}% and {}% on foggy_room and isotropic_fog, narrowly ({}%) "
        "on the mesh light box, and by {}% on the thin g = 0 stage"
    ).format(*(half_up(x, 0) for x in (min(far), max(far), against("foggy_room"), against("isotropic_fog"))),
             *(half_up(against(s), 1) for s in ("mesh_light_box", "two_quad_thin_g0")))


def fitted_variance_and_cost():
    f = fitted_default()
    n, lo, hi, g_lo, g_hi = f["battery"]
    assert g_lo == g_hi
    renders = report_time_per_sample("fitted_product").values()
    return (
        "On {} random configurations (σt·D from {} to {}, g from −{} to {}, every light orientation) it builds its fit on "
        "{}, where its variance is a median {:.2g}× that of the best of the paper's techniques chosen per configuration "
        "(90th percentile {:.2f}×); on the other {}, where ρ·T varies by less than a factor e over the lit range, it "
        "samples N alone; see [benchmarks/results/fitted.md](benchmarks/results/fitted.md). It costs {}× equi-angular as a sampler "
        "(the paper's T_T·N {}×, B_T(T_ρ·N) {}×; [sampling.md](benchmarks/results/sampling.md)) and {:.2f}× to "
        "{:.2f}× in full renders"
    ).format(
        n, lo, hi, g_lo, g_hi, int(n) - f["n_alone"], f["median"], f["p90"], f["n_alone"], half_up(sampling_cost("fitted_product"), 1),
        half_up(sampling_cost("taylor_tr_normal"), 1), half_up(sampling_cost("bezier_tr_taylor_phase_normal"), 1), min(renders), max(renders),
    )


def piece_and_bin_counts():
    pieces = fitted_default()["pieces"]
    rows = table_rows(read("benchmarks", "results", "sampling.md"), "| variant | technique |")
    bins = next(re.search(r"table (\d+) bins \(default\)", r[0]).group(1) for r in rows if "bins (default)" in r[0])
    return f"| `tabulated_product` | oracle | {bins}-bin table of the full product (slow, for reference) |\n" \
           f"| `fitted_product` | beyond the paper | N warped by a {pieces}-piece linear fit of ρ·T over the actual lit range |"


def qmc_tables():
    """qmc.md's two tables (max_depth 1, max_depth > 1): scene -> SMAPE ratio at equal time, as printed."""
    text = read("benchmarks", "results", "qmc.md")
    tables, current = [], None
    for line in text.splitlines():
        if line.startswith("| scene | spp Sobol'"):
            current = {}
            tables.append(current)
        elif current is not None and line.startswith("|") and not line.startswith("|---"):
            cells = [c.strip() for c in line.strip().strip("|").split("|")]
            current[cells[0]] = cells[5].strip("*").rstrip("x")
        else:
            current = None if not line.startswith("|") else current
    return tables


def qmc_at_equal_time():
    flat, deep = qmc_tables()
    grids = ("smoke_plume", "cloud_sun")
    homogeneous = sorted((float(v), v) for k, v in flat.items() if k not in grids + ("unseen_lamp_g09",))
    return (
        "At equal time Sobol' points bring SMAPE to {}x to {}x of independent sampling's on the gallery's homogeneous media "
        "at max_depth 1 ({}x on the unseen fog-lamp stage); they help little in grid media, whose delta and ratio tracking "
        "stay random ({}x, {}x), and at max_depth 4, where the bounces carry the noise ({}x)"
    ).format(homogeneous[0][1], homogeneous[-1][1], flat["unseen_lamp_g09"], flat["smoke_plume"], flat["cloud_sun"], deep["foggy_room"])


CLAIMS = {
    "Sobol' points against independent sampling (qmc.md)": qmc_at_equal_time,
    "the paper's techniques and fitted_product against equi-angular (REPORT.md)": paper_reductions,
    "fitted_product against the paper's best (REPORT.md)": fitted_against_the_papers_best,
    "fitted_product's variance and cost (fitted.md, sampling.md, REPORT.md)": fitted_variance_and_cost,
    "the oracle's bins and the fit's pieces (sampling.md, fitted.md)": piece_and_bin_counts,
}


@pytest.mark.parametrize("claim", sorted(CLAIMS))
def test_readme_quotes_the_generated_figures(claim):
    sentence = CLAIMS[claim]()
    assert squeeze(sentence) in squeeze(read("README.md")), f"README should say, from benchmarks/results/: {sentence}"


def test_a_changed_figure_is_caught():
    # the check is only as good as its parsers: a README with one figure changed must not pass
    readme = squeeze(read("README.md"))
    sentence = squeeze(fitted_variance_and_cost())
    assert sentence in readme
    changed = re.sub(r"It costs [0-9.]+×", "It costs 2.2×", sentence)
    assert changed != sentence and changed not in readme


def test_links_in_the_readme_and_docs_exist():
    for name in ["README.md"] + [os.path.join("docs", f) for f in sorted(os.listdir(os.path.join(ROOT, "docs")))]:
        folder = os.path.dirname(os.path.join(ROOT, name))
        for target in re.findall(r"\]\(([^)#]+)\)", read(name)):
            if "://" not in target:
                assert os.path.exists(os.path.join(folder, target)), f"{name} links to {target}, which does not exist"

