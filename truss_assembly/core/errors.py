"""Error types shared by the core and the commands."""

from __future__ import annotations


class UserError(ValueError):
    """A problem in user input (file, field, value) that the user can fix.

    The message is one line: ``<source>: <field>: <problem>``, e.g.
    ``config/trusses/bad.yaml: struts.7: unknown node id 12``.
    """

    def __init__(self, source: str, field: str, problem: str):
        self.source = str(source)
        self.field = str(field)
        self.problem = str(problem)
        super().__init__(f"{self.source}: {self.field}: {self.problem}")
