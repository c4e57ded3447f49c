"""mkdocs hooks: the generated reference (the CLI from its parser, the file formats as JSON schema)."""

from __future__ import annotations

import json
import re

from mkdocs.structure.files import File

MARKER = re.compile(r"<!-- phyplan:(cli|schema-link \w+) -->")


def on_files(files, config):
    from phyplan.docgen import schemas

    for name, schema in schemas().items():
        path = f"reference/schemas/{name}.schema.json"
        files.append(File.generated(config, path, content=json.dumps(schema, indent=2)))
    return files


def on_page_markdown(markdown, page, config, files):
    from phyplan.cli import parser
    from phyplan.docgen import cli_reference

    def fill(match):
        what = match.group(1)
        if what == "cli":
            return cli_reference(parser)
        name = what.split()[1]
        return f"[`{name}.schema.json`](schemas/{name}.schema.json)"

    return MARKER.sub(fill, markdown)
