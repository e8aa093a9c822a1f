"""The explainer: every field with its type, default, value and comment (`avoid config --explain`),
and docs/config.md generated from the same rows."""

from __future__ import annotations

import dataclasses
import difflib
import inspect
import json
import re
import typing

from avoidcli.config.checks import ConfigError
from avoidcli.config.schema import Config


def field_comments(cls: type) -> dict[str, str]:
    """Each field's comment in the dataclass's source (``name: type = default  # comment``,
    continued on the comment-only lines below it): the one place fields are documented."""
    comments: dict[str, str] = {}
    last = None
    for line in inspect.getsource(cls).splitlines():
        m = re.match(r"\s+(\w+): [^#]+?(?:#\s?(.*))?$", line)
        if (
            m
            and not line.strip().startswith(("def ", "#", "@"))
            and m.group(1) in {f.name for f in dataclasses.fields(cls)}
        ):
            last = m.group(1)
            comments[last] = (m.group(2) or "").strip()
        elif last and re.match(r"\s+#", line):
            comments[last] = (comments[last] + " " + line.strip().lstrip("#").strip()).strip()
        else:
            last = None
    return comments


def explain(cfg: Config, section: str | None = None) -> list[dict]:
    """Every field (of ``section``, or of all sections) with its type, default, current value
    and its comment: rows for `avoid config --explain` and docs/config.md."""
    rows: list[dict] = []
    default = Config()

    def walk(cls, current, base, prefix):
        hints = typing.get_type_hints(cls)
        notes = field_comments(cls)
        for f in dataclasses.fields(cls):
            value, dflt = getattr(current, f.name), getattr(base, f.name)
            if dataclasses.is_dataclass(hints[f.name]):
                walk(hints[f.name], value, dflt, f"{prefix}{f.name}.")
                continue
            rows.append(
                {
                    "field": prefix + f.name,
                    "type": _type_name(hints[f.name]),
                    "default": _show(dflt),
                    "value": _show(value),
                    "doc": notes.get(f.name, ""),
                    "section": cls.__doc__ or "",
                }
            )

    names = [f.name for f in dataclasses.fields(Config)]
    if section is None:
        walk(Config, cfg, default, "")
        return rows
    head = section.split(".")[0]
    if head not in names:
        close = difflib.get_close_matches(section, names, n=1)
        raise ConfigError(
            f"--explain {section!r}: no such config section; "
            + (f"did you mean '{close[0]}'?" if close else f"sections: {', '.join(names)}")
        )
    walk(Config, cfg, default, "")
    return [r for r in rows if r["field"] == section or r["field"].startswith(section + ".")]


def _type_name(tp) -> str:
    text = getattr(tp, "__name__", None) if not typing.get_args(tp) else None
    return text or str(tp).replace("typing.", "")


def _show(value) -> str:
    if isinstance(value, tuple):
        value = list(value)
    return json.dumps(value) if not isinstance(value, str) else value


# docs/ pages of the config reference, each within a reader's page: the run and its worlds, the
# flight, then learning; a section named in neither lands on the last page, so none is ever left out.
CONFIG_PAGES = {
    "config.md": ("Configuration: the run and its worlds", ("(top level)", "gen_world")),
    "config-flight.md": ("Configuration: the simulator, the pilot and recording", ("sim", "pilot", "record")),
    "config-learning.md": (
        "Configuration: learning and evaluation",
        ("preprocess", "model", "train", "eval", "dagger", "pipeline", "study"),
    ),
}


def config_markdown(page: str = "config.md") -> str:
    """The docs/ page ``page`` of CONFIG_PAGES: its sections and their fields, from the dataclasses
    (tests keep every page current)."""
    if page not in CONFIG_PAGES:
        raise ValueError(f"{page}: not a config page; one of {', '.join(CONFIG_PAGES)}")
    title, sections = CONFIG_PAGES[page]
    named = {s for _, secs in CONFIG_PAGES.values() for s in secs}
    last = page == list(CONFIG_PAGES)[-1]
    others = [f"[{p}]({p})" for p in CONFIG_PAGES if p != page]
    lines = [
        f"# {title}",
        "",
        f"Generated from `avoidcli/config/` by `avoid config --explain --markdown --page {page} > docs/{page}`; "
        "`tests/test_config.py` fails when it is not current. Every field can be set in a YAML file "
        "(`--config`) or on the command line (`--set section.field=value`). The other sections: "
        f"{', '.join(others)}.",
        "",
    ]
    section = None
    for r in explain(Config()):
        top = r["field"].split(".")[0] if "." in r["field"] else "(top level)"
        if top not in sections and not (last and top not in named):
            continue
        if top != section:
            section = top
            lines += [
                "",
                "## Top level" if top == "(top level)" else f"## `{top}`",
                "",
                r["section"].strip().splitlines()[0] if r["section"] else "",
                "",
                "| field | type | default | meaning |",
                "|---|---|---|---|",
            ]
        doc = r["doc"].replace("|", "\\|")
        lines.append(f"| `{r['field']}` | {r['type'].replace('|', '/')} | `{r['default']}` | {doc} |")
    return "\n".join(lines).replace("\n\n\n", "\n\n") + "\n"
