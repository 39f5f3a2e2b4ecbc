"""The ``fibre`` command line (Typer), a thin layer over taichi_fibre."""
import os
import sys

# The commands that run the engine (the ones taking --arch and --threads).
ENGINE_COMMANDS = ("run", "calibrate", "sweep", "reproduce", "population", "animate")


def main() -> None:
    """Entry point: start loading the engine's kernels, then import and run the Typer app.

    Every refusal is one line on stderr, ``error: ...``: click's usage errors
    (exit 2) as well as the commands' own; Ctrl-C anywhere exits 130, SIGTERM 143.
    """
    # This process uses no pydantic plugins: without this, building the first scenario model scans
    # every installed package's entry points for them (a user's own setting is kept).
    os.environ.setdefault("PYDANTIC_DISABLE_PLUGINS", "1")
    # NumPy's OpenBLAS starts its worker threads at import, and each spins for 2^28 cycles (about 0.1 s)
    # before it sleeps: on a machine with a core taken, that spin competes with the command itself.
    # 2^20 cycles (well under a millisecond) is enough between calls; the threads and the split of
    # every BLAS operation are as before, so no number changes (a user's own setting is kept).
    os.environ.setdefault("OPENBLAS_THREAD_TIMEOUT", "20")
    from taichi_fibre import signals

    signals.install()  # SIGTERM interrupts like Ctrl-C: finished work is kept, exit 143
    _warnings_in_one_line()
    try:
        code = _run(sys.argv[1:])
        signals.closing()  # the command is done: a signal from now on leaves its exit code
        _wait_for_preload()  # here, not at interpreter exit
    except KeyboardInterrupt as exc:
        import signal

        signal.signal(signal.SIGINT, signal.SIG_IGN)  # a second Ctrl-C while exiting makes no traceback
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        _error("interrupted")
        code = signals.exit_code(exc)
    sys.exit(code)


def _run(args: list[str]) -> int:
    """Parse ``args`` and run the command; its exit code.

    The Typer app's click command is run directly rather than by ``app()``:
    that would print usage errors as a box of several lines and turn Ctrl-C
    into a silent exit 130.
    """
    import errno

    args = _globals_first(args)
    _preload(args)
    import typer

    app = _app_for(args)

    # click's exceptions, or those of the copy of click that Typer >= 0.22 ships
    errors = sys.modules[typer.BadParameter.__module__]
    utils = sys.modules[typer.echo.__module__]
    no_args = getattr(errors, "NoArgsIsHelpError", ())
    command = typer.main.get_command(app)
    # Shell completion (the script of --show-completion/--install-completion sets _FIBRE_COMPLETE and
    # calls fibre): answered here, as click's own main() would, then exit
    command._main_shell_completion(ctx_args={}, prog_name="fibre", complete_var=None)
    try:
        with command.make_context("fibre", list(args)) as ctx:
            command.invoke(ctx)
        return 0
    except typer.Exit as exc:  # typer.Exit(code) of a command, --help
        return exc.exit_code
    except no_args as exc:  # plain ``fibre``: the help (Typer's rich help has printed it already)
        if exc.format_message():
            typer.echo(exc.format_message())
        return exc.exit_code
    except errors.UsageError as exc:  # unknown option or command, missing argument, bad value
        where = exc.ctx.command_path if exc.ctx is not None else "fibre"
        _error(f"{_sentence(exc.format_message())}; see '{where} --help'")
        return 2
    except errors.ClickException as exc:
        _error(_sentence(exc.format_message()))
        return 2
    except typer.Abort as exc:  # Ctrl-C or the end of the input at a prompt
        if isinstance(exc.__context__, EOFError):
            _error("no answer: the input ended at a prompt")
            return 2
        _error("interrupted")
        return 130
    except EOFError:
        _error("no answer: the input ended at a prompt")
        return 2
    except OSError as exc:
        if exc.errno != errno.EPIPE:
            raise
        # stdout closed by its reader (``fibre ... | head``): no more output, as click does
        sys.stdout = utils.PacifyFlushWrapper(sys.stdout)
        sys.stderr = utils.PacifyFlushWrapper(sys.stderr)
        return 1


# The options of ``fibre`` itself (before the command): accepted after the command's name too.
GLOBAL_OPTIONS = ("--plot-format",)


def _globals_first(args: list[str]) -> list[str]:
    """``args`` with ``fibre``'s own options (``GLOBAL_OPTIONS``, with their values) moved before the
    command wherever they stand before a ``--`` (``fibre run s.yaml --plot-format svg``)."""
    end = args.index("--") if "--" in args else len(args)
    front, rest, i = [], [], 0
    while i < end:
        name = args[i].split("=", 1)[0]
        if name in GLOBAL_OPTIONS:
            take = 1 if "=" in args[i] else 2
            front += args[i:i + take]
            i += take
        else:
            rest.append(args[i])
            i += 1
    return front + rest + args[end:]


def _app_for(args: list[str]):
    """The Typer app that parses ``args``: for ``fibre COMMAND ...`` a copy of the app holding only that
    command (Typer reads the parameters of every command it builds, a millisecond or more each, and
    the others are never used); the whole app for anything else (no command first, an option before
    it, a word that is no command, shell completion)."""
    import copy

    import typer

    from .app import app

    if not args or "_FIBRE_COMPLETE" in os.environ:
        return app
    chosen = [c for c in app.registered_commands
              if (c.name or typer.main.get_command_name(c.callback.__name__)) == args[0]]
    if len(chosen) != 1:
        return app
    one = copy.copy(app)
    one.registered_commands = chosen
    return one


def _sentence(message: str) -> str:
    """Click's message as one line in the house style: lower case first, no full stop."""
    text = " ".join(line.strip() for line in message.splitlines() if line.strip()).rstrip(".")
    if len(text) > 1 and text[0].isupper() and text[1].islower():
        text = text[0].lower() + text[1:]
    return text


def _warnings_in_one_line() -> None:
    """Every Python warning (the tool's own, or a library's) is one line on stderr, ``warning: ...``,
    each text once: no file, line or source line of Python's default format."""
    import warnings

    shown = set()

    def show(message, category, filename, lineno, file=None, line=None):
        text = " ".join(str(message).split())
        if text not in shown:
            shown.add(text)
            sys.stderr.write(f"warning: {text}\n")
            sys.stderr.flush()

    warnings.showwarning = show


def _error(message: str) -> None:
    """``error: message``, one line on stderr, like the commands' own refusals."""
    try:
        from rich.markup import escape

        from .render import err_console
    except Exception:  # interrupted before rich was imported, or it is broken: plain text
        sys.stderr.write(f"error: {message}\n")
        sys.stderr.flush()
        return
    err_console.print(f"[bold red]error:[/] {escape(message)}", highlight=False, soft_wrap=True)


def _wait_for_preload() -> None:
    """Wait for a kernel preload the command did not use (its thread is not a daemon)."""
    if "taichi_fibre.commands" in sys.modules:  # else no preload was started
        from taichi_fibre import commands

        commands.wait_for_preload()


def _preload(args: list[str]) -> None:
    """Load the AOT kernels in the background while Typer, rich and the input are read.

    Only for an engine command on the CPU with all cores (what ``runtime.init``
    will then ask for); anything else loads nothing here. The module is
    verified before the C API sees it, so a corrupt kernel cache cannot
    crash a command, whatever its input; and a preload that cannot even
    start is left to the command's own ``runtime.init`` to report.
    """
    names = [a.split("=")[0] for a in args]
    # the words, less the value of ``fibre --plot-format FORMAT`` (the one option before the command)
    words = [a for i, a in enumerate(args) if not a.startswith("-") and (i == 0 or args[i - 1] != "--plot-format")]
    if not words or words[0] not in ENGINE_COMMANDS or {"--help", "-h", "--threads"} & set(names):
        return
    if "--arch" in names:
        k = names.index("--arch")
        arch = args[k].split("=", 1)[1] if "=" in args[k] else (args[k + 1:k + 2] or [""])[0]
        if arch != "cpu":
            return
    from taichi_fibre import preload

    preload.start()
