"""The installed laws as a tool's ``--help`` shows them (the cli room keeps no classes)."""

from __future__ import annotations

import argparse

from arm_controller.controllers import registry


class LawListingParser(argparse.ArgumentParser):
    """An ArgumentParser whose ``--help`` ends with every registered law, broken ones marked
    (``name (broken: <distribution> <version>: <error>)``); computed only when help is printed."""

    def format_help(self) -> str:
        """The help text, the law listing as its epilog."""
        self.epilog = f"Installed control laws: {', '.join(registry.listing())}."
        return super().format_help()
