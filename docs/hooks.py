"""mkdocs hook: the scenario-key reference page, generated from the one field description of each
key (mjquad.scenario), so that the site lists every key with its range and reason, never a copy."""

from __future__ import annotations

from mkdocs.structure.files import File


def _cell(text, code: bool = False) -> str:
    """Text for a table cell: no column bar, no line break, and (outside code) no link brackets."""
    text = str(text).replace("|", "\\|").replace("\n", " ")
    return text.replace("`", "'") if code else text.replace("[", "\\[").replace("]", "\\]")


def keys_page() -> str:
    from mjquad.scenario import fields
    from mjquad.scenario.toml import every_key

    lines = ["# Scenario keys", "",
             "Every key a scenario file, `--set KEY=VALUE` or `mjquad.run(**{key: value})` takes, generated "
             "from its description in `mjquad/scenario/schema.py` (the same text `mjquad scenario keys` "
             "prints). A value outside its range is refused before anything runs: one line, exit 2.", "",
             "| key | accepted | default | meaning | why the range |", "|---|---|---|---|---|"]
    for path, spec, model, default in every_key():
        shown = "unset" if default is None else fields.literal(default) if isinstance(default, (str, int, float, tuple)) \
            else "table"
        owner = f" (`model = \"{model}\"`)" if model else ""
        lines.append(f"| `{path}` | {_cell(fields.accepted(spec))} | `{_cell(shown, code=True)}` | {_cell(spec.doc)}{owner} | "
                     f"{_cell(spec.why)} |")
    return "\n".join(lines) + "\n"


def on_files(files, config):
    files.append(File.generated(config, "reference/keys.md", content=keys_page()))
    return files
