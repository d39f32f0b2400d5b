"""``python -m hydrocli`` and the ``hydrocli`` script: signal handlers first, then the CLI."""

from hydrocli import interrupts


def main() -> None:
    """Install the signal handlers before anything heavy is imported, then run the CLI."""
    try:
        interrupts.install()
        # start-up boundary: the handlers first, so that a Ctrl-C landing in the imports of
        # typer and the schemas is an interrupt (exit 130) as well
        from hydrocli.cli import main as cli_main

        cli_main()
    except KeyboardInterrupt:  # during start-up, before the CLI's own handling
        interrupts.exit_now()
    except Exception:  # an import broken by a signal ("initialization failed") is the signal's
        if not interrupts.requested():
            raise
        interrupts.exit_now()


if __name__ == "__main__":
    main()
