"""``jdsmc margins``: gain, phase, delay and disk margins of a candidate, and its time-domain margins."""

from __future__ import annotations

import time

from jdsmc.cli.args import add_run_options, dry_run, int_at_least
from jdsmc.cli.outputs import check_out_dir, saving_partial
from jdsmc.cli.overrides import scenario_from_args

__all__ = ["add_parser", "run", "summary"]


def add_parser(sub) -> None:
    p = sub.add_parser("margins", help="gain, phase, delay and disk margins (loop broken at the actuator input)", description=__doc__)
    add_run_options(p, "robust", out_required=False)
    p.add_argument("--plant", choices=("design", "truth"), default="design",
                   help="close the loop through the design model (default) or the scenario's nominal truth with its actuator lag")
    p.add_argument("--seeds", type=int_at_least(0, "seeds", 2**16), default=64,
                   help="held-out seeds of the time-domain margins (default %(default)s; 0 skips them)")
    p.add_argument("--out", default="runs/margins", help="output directory (default %(default)s)")
    p.set_defaults(run=run)


def _db(v) -> str:
    return "inf" if v is None else f"{v:+.2f} dB"


def summary(m, name: str) -> str:
    """The one-screen summary of :class:`jdsmc.analysis.Margins`."""
    from jdsmc.analysis._margins import MIL_GAIN_DB, MIL_PHASE_DEG

    lines = [name]
    if not m.stable:
        return "\n".join(lines + [f"  the closed loop is UNSTABLE (spectral radius {m.spectral_radius:.6f}): no margins"])
    f = m.frequencies_rad_s
    where = " (inside the boundary layer of the sign law)" if m.boundary_layer else ""
    how = "the law has no switching function" if m.width is None else f"switching smooth at width {m.width:g}{where}"
    lines += [
        f"  linearised at rest, {how}; closed loop stable (spectral radius {m.spectral_radius:.6f})",
        f"  gain margin   up {_db(m.gain_db_upper)}" + ("" if f.get("phase_crossover_upper") is None else f" at {f['phase_crossover_upper']:.4g} rad/s")
        + f", down {_db(m.gain_db_lower)}" + ("" if f.get("phase_crossover_lower") is None else f" at {f['phase_crossover_lower']:.4g} rad/s"),
        "  phase margin  " + ("inf" if m.phase_deg is None else f"{m.phase_deg:.2f} deg at {f['gain_crossover']:.4g} rad/s")
        + ("" if m.delay_ms is None else f"; delay margin {m.delay_ms:.3f} ms ({m.delay_samples:.3f} samples)"),
        f"  disk margin   alpha {m.disk_alpha:.4f}: gain " + ("any" if m.disk_gain_db[0] is None else f"{m.disk_gain_db[0]:+.2f} / {m.disk_gain_db[1]:+.2f} dB")
        + f", phase +-{m.disk_phase_deg:.2f} deg at {f['disk']:.4g} rad/s",
        f"  MIL-F-9490D ({MIL_GAIN_DB:g} dB, {MIL_PHASE_DEG:g} deg): {'met' if m.meets() else 'NOT met'}",
    ]
    td = m.time_domain
    if td is not None and "note" in td:
        lines.append(f"  time domain: {td['note']}")
    elif td is not None:
        fmt = lambda v, b: f"{v:.3g}" + (" (at least)" if b[1] is None else "")  # noqa: E731
        b = td["brackets"]
        lines.append(
            f"  time domain (sign, actuator, disturbances, {td.get('seeds', '?')} seeds; no divergence, tracking, IAE <= 2x): effectiveness x"
            f" {fmt(td['gain_lower'], b.get('gain_lower', [0, 0]))} .. x{fmt(td['gain_upper'], b.get('gain_upper', [0, 0]))},"
            f" extra delay {td['delay_samples']} samples ({td['delay_ms']:.0f} ms)" + (" (at least)" if b.get("delay_samples", [0, 0])[1] is None else "")
        )
    return "\n".join(lines)


def run(args) -> int:
    scn = scenario_from_args(args)
    out = check_out_dir(args.out, claim=not getattr(args, "dry_run", False), writes=1e6, what="margins")
    plan = f"margins of {scn.law.name} through the {args.plant} plant" + (f", time-domain margins on {args.seeds} seeds" if args.seeds else "")
    if args.dry_run:
        return dry_run(scn, out, plan)

    from jdsmc.output._io import output_dir, write_json
    from jdsmc.output.plots import margins_figure, save
    from tuning.margins import loop_of, margins

    t0 = time.perf_counter()
    m = margins(scn, plant=args.plant)  # the linear margins: seconds
    if args.seeds:  # the time-domain margins: minutes; a Ctrl-C there keeps the linear ones
        import dataclasses

        import numpy as np

        from jdsmc.common._errors import Interrupted
        from tuning.simulated_margins import time_domain_margins

        t = scn.tuning
        with saving_partial(out, "margins", getattr(args, "argv", None)):
            try:
                td = time_domain_margins(scn.key(t.seed), scn, scn.law, scn.params, t.heldout_start + np.arange(args.seeds))
            except KeyboardInterrupt as err:
                done = f" ({err})" if str(err) else ""
                raise Interrupted(f"interrupted during the time-domain margins{done}; the linear margins were done",
                                  partial={"linear": m.to_json()}) from None
        m = dataclasses.replace(m, time_domain={**td, "seeds": args.seeds})
    loop = loop_of(scn, scn.law, scn.params, width=m.width, plant=args.plant)
    params = scn.law.as_dict(scn.params)
    name = f"{scn.law.name} ({', '.join(f'{k}={v:.4g}' for k, v in params.items())}) on {scn.name}, {args.plant} plant"
    with output_dir(out, "margins", getattr(args, "argv", None)):
        write_json(out / "margins.json", {"scenario": scn.name, "law": scn.law.name, "params": params, "plant": args.plant,
                                          **m.to_json(), "wall_s": time.perf_counter() - t0})
        save(margins_figure(loop, m, title=name), out / "margins.png")
    print(summary(m, name))
    print(f"wrote {out}/: margins.json, margins.png ({time.perf_counter() - t0:.1f} s)")
    return 0
