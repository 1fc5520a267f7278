"""The `hairusd` console script's entry point: SIGINT and SIGTERM blocked before anything is imported.

Importing hairusd imports usd-core and registers the schema plugin (up to half a second); a Ctrl-C in
that time would land inside usd-core's Python callbacks (printed as tracebacks, then swallowed) or
end in a traceback of the import. This module uses the standard library only and blocks both signals
first, so every thread the process starts inherits the mask; ``hairusd.interrupts`` then takes them
in a thread of its own (one line, exit 130 or 143). It is installed beside the package (CMakeLists).
"""
import signal


def run() -> None:
    signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
    from hairusd.cli import run as cli_run

    cli_run()


if __name__ == "__main__":
    run()
