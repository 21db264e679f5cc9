"""Command-line interface: ``pbrtex render | evaluate | import | export``.

Errors raised for bad input (``ValueError`` and its subclasses, pbrtex's I/O
errors, ``OSError``) are printed as one line ``pbrtex: error: ...`` and the
process exits with status 2; ``--debug`` shows the traceback instead.
"""

from __future__ import annotations

import sys

import click

from . import __version__


class _Group(click.Group):
    def invoke(self, ctx: click.Context):  # type: ignore[override]
        try:
            return super().invoke(ctx)
        except (click.exceptions.Exit, click.ClickException, click.Abort):
            raise
        except KeyboardInterrupt:
            click.echo("pbrtex: interrupted; finished files are kept, rerun to resume", err=True)
            sys.exit(130)
        except (ValueError, RuntimeError, OSError) as exc:
            if ctx.obj and ctx.obj.get("debug"):
                raise
            msg = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            click.echo(f"pbrtex: error: {msg}", err=True)
            sys.exit(2)


@click.group(cls=_Group)
@click.version_option(__version__, prog_name="pbrtex")
@click.option("--debug", is_flag=True, help="Show tracebacks instead of one-line errors.")
@click.pass_context
def main(ctx: click.Context, debug: bool) -> None:
    """pbrtex: synthetic photometric datasets and the thesis' experiments."""
    ctx.ensure_object(dict)
    ctx.obj["debug"] = debug
    from . import predict  # noqa: F401  (the built-in prediction methods first: they keep their table order)
    from . import registry

    registry.load_plugins()  # the built-in plug-ins and those of the entry-point group pbrtex.plugins


def _register() -> None:
    import importlib

    for mod, name in (("pbrtex.cli_render", "render"), ("pbrtex.cli_evaluate", "evaluate"),
                      ("pbrtex.cli_import", "import_"), ("pbrtex.cli_import", "export"),
                      ("pbrtex.cli_surface", "surface_")):
        try:
            m = importlib.import_module(mod)
        except ModuleNotFoundError as exc:
            if exc.name != mod:
                raise
            continue
        main.add_command(getattr(m, name))


_register()

if __name__ == "__main__":  # pragma: no cover
    main()
