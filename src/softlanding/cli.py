"""Command-line interface (Typer). Thin: parse, call the library, print, exit with a code.

Exit codes: 0 success (the run met its landing criteria; a Monte Carlo campaign completed);
1 the run finished but its solver/simulation status is not a success (a lunar solve that did
not converge; a quadrotor run that failed a landing criterion); 2 bad input (one line on
stderr naming the field, nothing written); 3 (``lunar``) every solve converged but the
landing did not meet ``[criteria]`` (summary.json: ``success: false``, ``criteria_detail``);
3 (``divert-map``) the map was solved but no site of it is reachable (``success: false``).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Annotated

import typer

from softlanding.core.errors import InputError

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    help="Guidance and control for autonomous vertical soft landing (lunar G-MPSP, quadrotor).",
)

#: ``softlanding lunar``: solved (every solve converged) but the landing missed its criteria.
EXIT_CRITERIA = 3

ConfigOpt = Annotated[
    Path | None, typer.Option("--config", help="TOML configuration file.", show_default=False)
]
SetOpt = Annotated[
    list[str] | None,
    typer.Option(
        "--set", "-s", help="Override one key, KEY=VALUE (repeatable).", show_default=False
    ),
]


SchedulerOpt = Annotated[
    str | None,
    typer.Option(
        "--scheduler",
        help="Dask scheduler, tcp://HOST:PORT: the chunks run on its workers (default: in "
        "this process, on the host devices).",
    ),
]
ConnectTimeoutOpt = Annotated[
    float,
    typer.Option(
        "--connect-timeout",
        help="Seconds to reach the --scheduler and check that it is a Dask scheduler.",
    ),
]


def _check_scheduler(scheduler: str | None, connect_timeout: float) -> None:
    """The ``--scheduler`` and ``--connect-timeout`` checks (InputError naming the option)."""
    if not (0.0 < connect_timeout <= 3600.0):
        raise InputError("--connect-timeout", "must lie in (0, 3600] s", got=connect_timeout)
    if scheduler is not None and "://" not in scheduler:
        raise InputError("--scheduler", "must be an address like tcp://HOST:PORT", got=scheduler)


def _configure() -> None:
    """``softlanding.configure()`` (float64 and the XLA CPU set-up, docs/performance.md) before
    any library module is imported; ``--help`` and argument errors never get here."""
    import softlanding

    softlanding.configure()


def _enable_compile_cache() -> None:
    """Persistent XLA compilation cache for CLI runs (speeds up repeated invocations)."""
    import jax

    cache = Path(os.environ.get("SOFTLANDING_CACHE", Path.home() / ".cache" / "softlanding"))
    try:
        (cache / "jax").mkdir(parents=True, exist_ok=True)
        jax.config.update("jax_compilation_cache_dir", str(cache / "jax"))
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)
    except OSError:
        pass


def _report(out: Path) -> None:
    """Write the run folder's self-contained HTML report and say where it is."""
    from softlanding.report import write_html_report

    typer.echo(f"report: {write_html_report(out).resolve()}")


def _fail(err: InputError) -> None:
    typer.echo(f"error: {err}", err=True)
    raise typer.Exit(code=2)


@app.command()
def lunar(
    config: ConfigOpt = None,
    set_: SetOpt = None,
    out: Annotated[Path, typer.Option("--out", help="Run folder to write.")] = Path("runs/lunar"),
) -> None:
    """Lunar terminal descent with G-MPSP guidance (report section 3)."""
    try:
        _configure()
        from softlanding.io.config import load_config
        from softlanding.io.run_folder import RunLock
        from softlanding.lunar.app import LunarConfig, run_lunar

        cfg = load_config(LunarConfig, config, set_ or [])
        _enable_compile_cache()
        with RunLock(out, echo=typer.echo):  # the run and its report
            summary = run_lunar(cfg, out, echo=typer.echo)
            _report(out)
    except InputError as err:
        _fail(err)
        return
    if not summary.get("converged"):
        raise typer.Exit(code=1)
    raise typer.Exit(code=0 if summary.get("success") else EXIT_CRITERIA)


@app.command()
def quadrotor(
    scenario: Annotated[
        str, typer.Option("--scenario", help="landing | spiral | deck")
    ] = "landing",
    controller: Annotated[
        str, typer.Option("--controller", help="adaptive | di | pid")
    ] = "adaptive",
    compare: Annotated[
        bool, typer.Option("--compare", help="Run all controllers with/without flapping.")
    ] = False,
    config: ConfigOpt = None,
    set_: SetOpt = None,
    out: Annotated[Path, typer.Option("--out", help="Run folder to write.")] = Path(
        "runs/quadrotor"
    ),
) -> None:
    """Quadrotor soft landing with neuro-adaptive dynamic inversion (report section 2)."""
    try:
        _configure()
        from softlanding.io.config import load_config
        from softlanding.io.run_folder import RunLock
        from softlanding.quadrotor.app import QuadrotorConfig, run_quadrotor

        if scenario not in ("landing", "spiral", "deck"):
            raise InputError(
                "--scenario", "must be one of 'landing', 'spiral', 'deck'", got=scenario
            )
        if controller not in ("adaptive", "di", "pid"):
            raise InputError(
                "--controller", "must be one of 'adaptive', 'di', 'pid'", got=controller
            )
        cfg = load_config(QuadrotorConfig, config, set_ or [])
        _enable_compile_cache()
        with RunLock(out, echo=typer.echo):  # the run and its report
            summary = run_quadrotor(
                cfg, out, scenario=scenario, controller=controller, compare=compare, echo=typer.echo
            )
            _report(out)
    except InputError as err:
        _fail(err)
        return
    raise typer.Exit(code=0 if summary.get("success", True) else 1)


@app.command()
def montecarlo(
    vehicle: Annotated[
        str,
        typer.Argument(help="lunar | quadrotor | quadrotor_last_metre | toy (the template)"),
    ],
    runs: Annotated[
        int | None, typer.Option("--runs", help="Number of runs (overrides 'runs').")
    ] = None,
    config: ConfigOpt = None,
    set_: SetOpt = None,
    out: Annotated[
        Path | None, typer.Option("--out", help="Run folder (default: runs/mc_VEHICLE).")
    ] = None,
    scheduler: SchedulerOpt = None,
    connect_timeout: ConnectTimeoutOpt = 10.0,
    chunk_size: Annotated[
        int | None, typer.Option("--chunk-size", help="Runs per vmap batch (overrides config).")
    ] = None,
    replay_run: Annotated[
        int | None,
        typer.Option("--replay", help="Re-run run K alone, print its row as JSON, write nothing."),
    ] = None,
    devices: Annotated[
        int | None,
        typer.Option(
            "--devices",
            help="Host devices each chunk is sharded over (overrides 'devices'; 0 = all).",
        ),
    ] = None,
    progress: Annotated[bool, typer.Option(help="Show the progress bar.")] = True,
) -> None:
    """Monte Carlo dispersion campaign (see docs/montecarlo.md); resumes finished chunks."""
    try:
        import json

        _configure()
        from softlanding.montecarlo import load_adapter, load_campaign, make_campaign
        from softlanding.montecarlo.runner import replay, run_campaign

        if runs is not None and runs < 1:
            raise InputError("--runs", "must be >= 1", got=runs)
        if chunk_size is not None and chunk_size < 1:
            raise InputError("--chunk-size", "must be >= 1", got=chunk_size)
        if devices is not None and devices < 0:
            raise InputError("--devices", "must be >= 0", got=devices)
        _check_scheduler(scheduler, connect_timeout)
        adapter = load_adapter(vehicle)
        sets = list(set_ or [])
        if runs is not None:
            sets.append(f"runs={runs}")
        if chunk_size is not None:
            sets.append(f"chunk_size={chunk_size}")
        if devices is not None:
            sets.append(f"devices={devices}")
        cfg, resolved = load_campaign(adapter, config, sets)
        campaign = make_campaign(vehicle, cfg)
        _enable_compile_cache()
        if replay_run is not None:
            typer.echo(json.dumps(replay(campaign, replay_run)))
            raise typer.Exit(code=0)
        folder = out if out is not None else Path("runs") / f"mc_{adapter.name}"
        from softlanding.io.run_folder import RunLock
        from softlanding.montecarlo.config import dispersion_summary

        typer.echo(dispersion_summary(adapter, cfg, resolved))

        with RunLock(folder, echo=typer.echo):  # the campaign and its report
            summary = run_campaign(
                campaign,
                folder,
                scheduler=scheduler,
                progress=progress,
                connect_timeout_s=connect_timeout,
                echo=typer.echo,
            )
            rate = summary["success_rate"]
            typer.echo(
                f"{summary['runs']} runs, success rate {100 * rate:.2f} % -> {folder.resolve()}"
            )
            _report(folder)
    except InputError as err:
        _fail(err)
        return
    raise typer.Exit(code=0)


@app.command("divert-map")
def divert_map(
    config: ConfigOpt = None,
    set_: SetOpt = None,
    out: Annotated[Path, typer.Option("--out", help="Run folder to write.")] = Path(
        "runs/divert_map"
    ),
    scheduler: SchedulerOpt = None,
    connect_timeout: ConnectTimeoutOpt = 10.0,
    progress: Annotated[bool, typer.Option(help="Show the progress bar.")] = True,
) -> None:
    """Divert map: the landing solved to every site of a grid (docs/divert.md)."""
    try:
        _configure()
        from softlanding.io.config import load_config
        from softlanding.io.run_folder import RunLock
        from softlanding.lunar.config import LunarConfig
        from softlanding.lunar.divert_app import run_divert_map

        _check_scheduler(scheduler, connect_timeout)
        cfg = load_config(LunarConfig, config, set_ or [])
        _enable_compile_cache()
        client = None
        if scheduler is not None:
            from softlanding.montecarlo.dask_connect import connect

            client = connect(scheduler, connect_timeout)
        try:
            with RunLock(out, echo=typer.echo):
                summary = run_divert_map(cfg, out, echo=typer.echo, client=client,
                                         progress=progress)  # fmt: skip
                _report(out)
        finally:
            if client is not None:
                client.close()
    except InputError as err:
        _fail(err)
        return
    raise typer.Exit(code=0 if summary["success"] else EXIT_CRITERIA)


@app.command()
def report(
    dirs: Annotated[
        list[Path],
        typer.Argument(
            help="A run folder (rebuilds its report.html), or two (DIR_A DIR_B: side by side).",
            show_default=False,
        ),
    ],
    out: Annotated[
        Path | None,
        typer.Option(
            "--out",
            help="Page of two runs: file to write (default: compare_A_vs_B.html beside DIR_A).",
            show_default=False,
        ),
    ] = None,
) -> None:
    """Rebuild the HTML page of a run folder, or put two runs side by side."""
    try:
        from softlanding.report import write_comparison, write_html_report

        if len(dirs) > 2:
            raise InputError("DIR", "give one run folder, or two to compare", got=len(dirs))
        if len(dirs) == 1:
            if out is not None:
                raise InputError("--out", "only with two run folders (DIR_A DIR_B)")
            path = write_html_report(dirs[0])
        else:
            path = write_comparison(dirs[0], dirs[1], out)
    except InputError as err:
        _fail(err)
        return
    typer.echo(f"report: {path.resolve()}")


def main() -> None:
    """Console-script entry point. Usage errors (unknown option, bad option value, missing
    argument) are one line on stderr, ``error: ...``, exit code 2, like bad config input."""
    import sys

    # Typer raises its own (vendored) click exceptions; find them from its public BadParameter
    usage_error = next(c for c in typer.BadParameter.__mro__ if c.__name__ == "UsageError")
    no_args = getattr(sys.modules[typer.BadParameter.__module__], "NoArgsIsHelpError", ())
    try:
        code = app(standalone_mode=False)
    except no_args:  # bare `softlanding`: Typer has already printed the help
        sys.exit(0)
    except usage_error as err:
        where = f" (see {err.ctx.command_path} --help)" if err.ctx else ""
        message = " ".join(err.format_message().split())
        typer.echo(f"error: {message}{where}", err=True)
        sys.exit(2)
    except (typer.Abort, KeyboardInterrupt):
        typer.echo("aborted", err=True)
        sys.exit(130)
    sys.exit(code if isinstance(code, int) else 0)


if __name__ == "__main__":
    main()
