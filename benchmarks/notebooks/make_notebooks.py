"""Write the benchmark notebooks (stored without outputs). Run: python benchmarks/notebooks/make_notebooks.py

Each notebook reads JDSMC_NB_SMALL=1 (set by the test that executes them in CI) to run at a small size.
"""

from pathlib import Path

import nbformat as nbf

HERE = Path(__file__).parent
SIZE = '''import os
SMALL = os.environ.get("JDSMC_NB_SMALL") == "1"   # CI executes every notebook at a small size
'''


def nb(cells):
    book = nbf.v4.new_notebook()
    book.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    book.cells = [nbf.v4.new_markdown_cell(c[1]) if c[0] == "md" else nbf.v4.new_code_cell(c[1]) for c in cells]
    return book


NOTEBOOKS = {
    "paper_reproduction.ipynb": [
        ("md", "# Paper reproduction\nFigures 1-7 of the paper (docs/model.md §8) and the claims table, computed from metrics. "
               "`jdsmc reproduce --out DIR` writes the same as files."),
        ("code", SIZE + "import matplotlib\nmatplotlib.use('Agg')\nfrom IPython.display import Markdown, display\n"
                 "from jdsmc.analysis import figure_runs, claims, claims_summary_markdown\nfrom jdsmc.output.plots import response_figure"),
        ("code", "runs_by_fig = {fig: figure_runs(fig) for fig in range(1, 8)}\n"
                 "scn, runs = runs_by_fig[4]\n"
                 "fig = response_figure([r[2]['sine'][0] for r in runs], [r[0] for r in runs], title='Fig. 4: observer gain g, slow disturbance')\nfig"),
        ("code", "rows = claims(runs_by_fig, seeds=4 if SMALL else 64)\n"
                 "print(sum(r['holds'] for r in rows), 'of', len(rows), 'rows hold')\n"
                 "display(Markdown(claims_summary_markdown(rows)))"),
        ("code", "for r in rows:\n    if not r['holds']:\n        print(f\"{r['id']}: {r['values']}\\n   why: {r['why_not']}\")"),
    ],
    "controller_comparison.ipynb": [
        ("md", "# Controller comparison\nIs the paper's law worth it? Every law (docs/model.md §10) tuned by the same tuner on the same "
               "training seeds and budget, plus CMA-ES per law, then judged on the same held-out seeds with exact `sign` "
               "switching. `jdsmc compare --scenario robust --out DIR` writes the same as files."),
        ("code", SIZE + "import dataclasses\nimport matplotlib\nmatplotlib.use('Agg')\nfrom IPython.display import Markdown, display\n"
                 "import tuning\nfrom jdsmc import laws, load_scenario\nfrom tuning.plots import comparison_figure\nprint(laws.names())"),
        ("code", "scn = load_scenario('robust')\nnames = laws.names()  # every registered law\nif SMALL:\n"
                 "    scn = scn.replace(horizon=0.5, steady_start=0.25, tuning=dataclasses.replace(scn.tuning, steps=3, train_seeds=2, heldout_seeds=4, restarts=2, restart_pool=4, validation_seeds=2))\n"
                 "    names = ('improved', 'pid')\n"
                 "result = tuning.compare(scn.key(scn.tuning.seed), scn, laws=names, cma=not SMALL, progress=print)"),
        ("code", "display(Markdown(tuning.comparison_markdown(result)))"),
        ("code", "comparison_figure(result)"),
    ],
    "gain_tuning.ipynb": [
        ("md", "# Gain tuning\nTune c1, c2, q, eps, g on the `robust` scenario with optax, then compare with the paper's gains "
               "on held-out seeds with the deployed `sign` switching."),
        ("code", SIZE + "import dataclasses\nimport matplotlib\nmatplotlib.use('Agg')\nimport tuning\n"
                 "from jdsmc import load_scenario\nfrom tuning.plots import cost_figure, responses_figure"),
        ("code", "scn = load_scenario('robust')\nif SMALL:\n"
                 "    scn = scn.replace(horizon=2.0, steady_start=1.0, tuning=dataclasses.replace(scn.tuning, steps=10, train_seeds=4, heldout_seeds=8, restarts=2, restart_pool=4, validation_seeds=2))\n"
                 "result = tuning.tune(scn.key(scn.tuning.seed), scn)\nprint(result.params.as_dict(), f'{result.wall_s:.1f} s')\ncost_figure(result.history)"),
        ("code", "report = tuning.heldout_report(scn.key(scn.tuning.seed), scn, {'tuned': result.params, **tuning.reference_candidates(scn)})\n"
                 "for name, c in report['candidates'].items():\n"
                 "    print(f\"{name:12s} held-out cost sign {c['heldout/sign']['cost']:.4f}  smooth {c['heldout/smooth']['cost']:.4f}"
                 "  robustness condition holds: {c['robustness_condition']['holds']}\")"),
        ("code", "responses_figure(scn, {'paper': tuning.reference_candidates(scn)['paper'], 'tuned': result.params})"),
    ],
    "robustness_montecarlo.ipynb": [
        ("md", "# Robustness Monte Carlo\nDistributions of metrics over seeds and plant samples, and the failure (divergence) rate "
               "against the size of the plant uncertainty, with an unmodelled actuator lag (20 ms) and rate limit (150 deg/s): "
               "the combination docs/model.md §5 calls fragile for this one-step-inverting law."),
        ("code", SIZE + "import dataclasses\nimport jax\nimport matplotlib\nmatplotlib.use('Agg')\nimport matplotlib.pyplot as plt\n"
                 "from jdsmc import PAPER_IMPROVED, PAPER_TRADITIONAL, Actuator, Uncertainty, laws, load_scenario, monte_carlo\n"
                 "from jdsmc.output.plots import histogram_figure\n"
                 "N = 16 if SMALL else 1024"),
        ("code", "scn = load_scenario('robust')\nif SMALL:\n    scn = scn.replace(horizon=2.0, steady_start=1.0)\n"
                 "res = monte_carlo(jax.random.key(0), scn, PAPER_IMPROVED, N)\n"
                 "histogram_figure(res.per_seed, ['iae', 'rms_e_steady', 'tv_u_per_s', 'max_u'], labels=res.commands, diverged=res.diverged, title='robust, paper gains')"),
        ("code", "fragile = scn.replace(actuator=Actuator(limit=20.0, rate_limit=150.0, lag_tau=0.02))\n"
                 "scales = [0.0, 0.5, 1.0, 1.5, 1.9]\nrates = {}\n"
                 "for name, g in (('improved', PAPER_IMPROVED), ('traditional', PAPER_TRADITIONAL)):\n"
                 "    law = laws.get(name)\n"
                 "    rates[name] = []\n"
                 "    for k in scales:\n"
                 "        u = Uncertainty(cma=0.3 * k, cmd=0.2 * k, cmw=0.5 * k)\n"
                 "        r = monte_carlo(jax.random.key(1), fragile.replace(uncertainty=u), g, N, law=law)\n"
                 "        rates[name].append(r.diverged.any(axis=1).mean())\n"
                 "fig, ax = plt.subplots(figsize=(6, 3))\n"
                 "for name, v in rates.items():\n    ax.plot(scales, v, 'o-', label=name)\n"
                 "ax.set_xlabel('uncertainty scale (1 = Cma ±30 %, Cmd ±20 %, Cmw ±50 %)'); ax.set_ylabel('fraction of seeds diverged'); ax.legend(); ax.grid(alpha=0.3)\n"
                 "print(rates)\nfig"),
    ],
    "flight_envelope.ipynb": [
        ("md", "# Flight envelope\nThe paper tunes one flight condition (35 km, 1950 m/s). Here: the default envelope of docs/model.md §11 "
               "(30-45 km, Mach 5-8, Q 2.6-53.6 kPa), fixed gains and a 4-knot gain schedule in log Q tuned over a 4 x 4 grid, "
               "judged on held-out points x held-out seeds with `sign`, then a glide from (45 km, M 8) to (30 km, M 5) at 1.33x the "
               "plant uncertainty. `jdsmc tune --scenario envelope` and `jdsmc glide --from gains.json` write the same as files."),
        ("code", SIZE + "import dataclasses\nimport matplotlib\nmatplotlib.use('Agg')\n"
                 "from jdsmc import load_scenario\nfrom jdsmc.analysis import envelope_grid, envelope_monte_carlo\n"
                 "from jdsmc.analysis import glide_monte_carlo, glide_trajectories\nfrom jdsmc.output.plots import envelope_maps, glide_figure\n"
                 "from tuning.envelope import tune_envelope, envelope_report, envelope_table"),
        ("code", "scn = load_scenario('envelope')\nif SMALL:\n"
                 "    scn = scn.replace(horizon=0.5, steady_start=0.25,\n"
                 "                      tuning=dataclasses.replace(scn.tuning, steps=3, train_seeds=2, heldout_seeds=3, restarts=1, restart_pool=0),\n"
                 "                      envelope=dataclasses.replace(scn.envelope, grid=(2, 1), heldout_points=2, knots=2))\n"
                 "res = tune_envelope(scn.key(scn.tuning.seed), scn)\nprint(f'{res.wall_s:.1f} s; fixed gains', scn.law.as_dict(res.fixed))"),
        ("code", "report = envelope_report(scn.key(scn.tuning.seed), scn, {'paper': scn.params, 'fixed': res.fixed, 'schedule': res.schedule})\nprint(envelope_table(report))"),
        ("code", "n = 2 if SMALL else 6\nh, M = envelope_grid(scn.envelope.h_km, scn.envelope.mach, (n, n))\n"
                 "sign = scn.law.replace(switching='sign')\n"
                 "for name, p in (('paper', scn.params), ('schedule', res.schedule)):\n"
                 "    display(envelope_maps(envelope_monte_carlo(scn.key(), scn, p, h, M, 2 if SMALL else 16, law=sign), (n, n), f'{name} over the envelope'))"),
        ("code", "glide = load_scenario('glide')\nif SMALL:\n    glide = glide.replace(horizon=0.5, steady_start=0.25)\n"
                 "cands = {'paper': glide.params, 'fixed': res.fixed, 'schedule': res.schedule}\n"
                 "for name, p in cands.items():\n"
                 "    r = glide_monte_carlo(glide.key(), glide, p, 4 if SMALL else 64, law=sign)\n"
                 "    print(f\"{name:9s} IAE {r['metrics']['iae'].mean():.4f}  TV(u)/s {r['metrics']['tv_u_per_s'].mean():.2f}  diverged {int(r['diverged'].sum())}/{r['diverged'].size}\")\n"
                 "runs = {name: glide_trajectories(glide.key(), glide, p, 0, law=sign)[0] for name, p in cands.items()}\n"
                 "glide_figure(runs, glide_trajectories(glide.key(), glide, glide.params, 0)[1], 1, 'step')"),
    ],
    "nonlinear_vehicle.ipynb": [
        ("md", "# The nonlinear vehicle: the design-model gap\nThe winged-cone hypersonic vehicle (docs/model.md §13) as the truth, "
               "its short-period linearisation as the design model. Each law is tuned on the linear model (`winged-cone-linear`) and "
               "on the vehicle (`winged-cone`), and all are judged on the same held-out vehicles with `sign`, over the scenario's "
               "horizon and a longer one. `python benchmarks/design_gap.py` runs the same at full size (docs/nonlinear.md)."),
        ("code", SIZE + "import dataclasses\nimport matplotlib\nmatplotlib.use('Agg')\nfrom IPython.display import Markdown, display\n"
                 "from jdsmc import laws, load_scenario\nfrom jdsmc import run_seed\nfrom jdsmc.output.plots import response_figure\n"
                 "from tuning.gap import design_gap, gap_markdown"),
        ("code", "nl, li = load_scenario('winged-cone'), load_scenario('winged-cone-linear')\nnames = ('improved', 'traditional', 'power_rate', 'super_twisting', 'pid')\n"
                 "long = 30.0\nif SMALL:\n"
                 "    small = lambda s: s.replace(horizon=0.5, steady_start=0.25, tuning=dataclasses.replace(s.tuning, steps=2, train_seeds=2, heldout_seeds=3, restarts=1, restart_pool=0))\n"
                 "    nl, li, names, long = small(nl), small(li), ('pid',), 1.0\n"
                 "res = design_gap(nl.key(nl.tuning.seed), nl, li, names, long_horizon=long, progress=print)\ndisplay(Markdown(gap_markdown(res)))"),
        ("code", "trajs = []\nshown = [n for n in ('paper', 'improved/linear', 'pid/linear') if n in res['rows']]\nfor name in shown:\n"
                 "    row = res['rows'][name]\n    law = laws.get(row['law']).replace(switching='sign')\n"
                 "    runs = run_seed(nl.key(), nl.replace(law=law, params=law.params(**row['params'])), seed=0)\n"
                 "    trajs.append(next(tr for label, tr, _ in runs if label == 'pullup'))\n"
                 "response_figure(trajs, list(shown), title='pull-up on the nominal vehicle: alpha, q, de, V, gamma, h', observer=False)"),
    ],
    "performance.ipynb": [
        ("md", "# Performance\nMonte Carlo throughput of the JAX simulator against the NumPy and Numba baselines of "
               "`benchmarks/throughput.py` (same process). Full-size numbers: `python benchmarks/throughput.py`."),
        ("code", SIZE + "import sys, pathlib\nsys.path.insert(0, str(pathlib.Path.cwd().parent))\n"
                 "import throughput\n"
                 "table = throughput.run(batch=256 if SMALL else 16384, horizon=200 if SMALL else 2000, repeats=2 if SMALL else 5)\n"
                 "throughput.print_table(table)"),
    ],
}

if __name__ == "__main__":
    for name, cells in NOTEBOOKS.items():
        nbf.write(nb(cells), HERE / name)
        print("wrote", HERE / name)
