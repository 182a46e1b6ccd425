"""``jdsmc export``: the tuned law as C99 (jdsmc_controller.h, .c), golden vectors and a check harness, and with
``--fmu`` the same controller as FMI 2.0 co-simulation FMUs (float and double) (docs/export.md)."""

from __future__ import annotations

from jdsmc.cli.args import add_run_options, dry_run
from jdsmc.cli.outputs import check_out_dir
from jdsmc.cli.overrides import scenario_from_args

__all__ = ["add_parser", "run"]


def add_parser(sub) -> None:
    p = sub.add_parser("export", help="the tuned law as C99 source with golden vectors (docs/export.md)", description=__doc__)
    add_run_options(p, "robust", out_required=False)
    p.add_argument("--out", default="runs/export", help="output directory (default %(default)s)")
    p.add_argument("--fixed", action="store_true",
                   help="from a scheduled tune's gains.json: export its fixed gains ('tuned') instead of its gain schedule")
    p.add_argument("--prefix", default="jdsmc",
                   help="the C names' prefix and the files' (PREFIX_controller.h, PREFIX_step, ...): two controllers in one program"
                        " (default %(default)s)")
    p.add_argument("--fmu", action="store_true",
                   help="also write jdsmc_controller.fmu (float) and jdsmc_controller_double.fmu: FMI 2.0 co-simulation, compiled"
                        " here with the system C compiler (needs fmpy's FMI headers: pip install 'jdsmc[fmu]')")
    p.set_defaults(run=run)


def run(args) -> int:

    from jdsmc.common._errors import ConfigError

    notes = []
    given = any(a.startswith("--sc") for a in getattr(args, "argv", []))  # --scenario X, --scenario=X, an abbreviation
    if getattr(args, "from_file", None) and not given:
        args.scenario, notes = _tuned_on(args.from_file)
    scn = scenario_from_args(args)
    from jdsmc.output._c_names import check_prefix
    from jdsmc.output._export import EXPORTABLE, export_c
    from jdsmc.output._fmu import export_fmu, fmi_headers

    if scn.law.name not in EXPORTABLE:
        raise ConfigError(f"export: law {scn.law.name!r} has no C form; the built-in laws export: {', '.join(EXPORTABLE)}")
    out = check_out_dir(args.out, claim=not getattr(args, "dry_run", False), writes=scn.N * 2 * 6 * 25 + 2e4, what="export")
    prefix = check_prefix(getattr(args, "prefix", "jdsmc"))  # a bad --prefix: one line before anything is computed
    if getattr(args, "fmu", False):
        fmi_headers()  # fmpy missing: one line before anything is computed
    if args.dry_run:
        return dry_run(scn, out, f"export {scn.law.name} as C99" + (" and as FMUs" if getattr(args, "fmu", False) else ""))
    from jdsmc.output._io import output_dir, write_json

    schedule, note = _schedule(args, scn)
    with output_dir(out, "export", getattr(args, "argv", None)):
        fmu = export_fmu(scn, scn.law, scn.params, out, schedule=schedule, prefix=prefix) if getattr(args, "fmu", False) else None
        info = fmu.c if fmu is not None else export_c(scn, scn.law, scn.params, out, schedule=schedule, prefix=prefix)
        write_json(out / "export.json", {"scenario": scn.name, **info.to_json(), **({"fmu": fmu.to_json()} if fmu else {}),
                                         **({"note": note} if note else {})})
    params = ", ".join(f"{k}={v:.6g}" for k, v in info.params.items())
    if schedule is None:
        what = f"({params})"
    elif schedule.variable == "log_Q":
        what = f"a {schedule.knots}-knot gain schedule in Q (jdsmc_step_scheduled)"
    else:
        what = (f"a {schedule.knots}-knot gain schedule in {schedule.variable} (jdsmc_step reads its table of"
                f" {info.schedule['table_entries']} entries at every step)")
    print(f"exported {info.law} {what}; switching {info.switching}, on {scn.name}'s design model"
          + (f", limiter {info.limiter}" if info.limiter else ""))
    for n in [*notes, *([note] if note else [])]:
        print(f"note: {n}")
    print(f"golden runs: {info.golden_rounding}")
    print(f"wrote {out}/: {', '.join([*info.files, *(fmu.fmus if fmu else ())])}, export.json")
    print(f"check it: cd {out} && cc -std=c99 -O2 -ffp-contract=off golden_check.c {info.files[1]} -lm -o golden_check && ./golden_check")
    if fmu:
        print(f"FMUs: FMI {fmu.fmi_version} co-simulation, {fmu.platform}, built by {fmu.compiler}; step h = n * T = n * {scn.T:g} s;"
              f" try it: python -m fmpy info {out}/{fmu.fmus[0]}")
    return 0


def _tuned_on(path) -> tuple[str, list[str]]:
    """The scenario a gains.json was tuned on (its design model and limiter are the controller's): its
    file where it names one (``scenario_file``), else its built-in name; and the notes to print."""
    import hashlib
    import json
    from pathlib import Path

    from jdsmc.common._errors import ConfigError

    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return "robust", []  # scenario_from_args reports a bad file with one line
    if not isinstance(data, dict):
        return "robust", []
    name, file, digest = data.get("scenario"), data.get("scenario_file"), data.get("scenario_sha256")
    if not isinstance(file, str):
        return (name if isinstance(name, str) else "robust"), []
    f = Path(file)
    if not f.is_file():
        raise ConfigError(f"export --from {path}: its gains were tuned on the scenario file {file}, which is not there any more;"
                          " pass --scenario FILE (the scenario to export on)")
    now = hashlib.sha256(f.read_bytes()).hexdigest()
    notes = [] if now == digest else [f"the scenario file {file} changed since these gains were tuned on it (sha256 {str(digest)[:12]}... then,"
                                      f" {now[:12]}... now): the controller is exported on the file as it is now"]
    return file, notes


def _schedule(args, scn):
    """The gain schedule of ``--from``'s gains.json (an envelope tune's, or a schedule in alpha), unless ``--fixed``; and a
    note when the schedule was tuned with a scheduled design model, which the C does not carry."""
    import json
    from pathlib import Path

    from jdsmc.sim._schedule import schedule_from_json

    path = getattr(args, "from_file", None)
    if not path or args.fixed:
        return None, None
    data = json.loads(Path(path).read_text(encoding="utf-8"))  # scenario_from_args has read it already
    if "schedule" not in data:
        return None, None
    sched = schedule_from_json(data["schedule"], scn.law, scn.T, where=f"--from {path}: schedule")
    env = data.get("envelope")
    note = None
    if isinstance(env, dict) and env.get("scheduled_model"):
        note = ("the schedule was tuned with the design model scheduled too (the plant's model at each operating point);"
                " the exported controller uses the scenario's design model at every Q (docs/export.md)")
    return sched, note
