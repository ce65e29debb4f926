"""`gaitid norms import FILE --name NAME [--lab LAB] [--speed S] [--source TEXT] [--licence TEXT]`"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def _fail(message: str) -> int:
    print(f"gaitid norms: {message}", file=sys.stderr)
    return 2


def norms_import(args: argparse.Namespace) -> int:
    from sqlalchemy import select

    from app.accounts_cli import _db
    from app.errors import DomainError
    from app.models import Lab
    from app.norms import service
    from app.settings import get_settings
    from core.errors import CoreError

    try:
        data = json.loads(Path(args.file).read_bytes())
    except OSError as exc:
        return _fail(f"cannot read {args.file}: {exc.strerror}")
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        return _fail(f"{args.file}: not valid JSON ({exc})")
    try:
        with _db(get_settings()) as db:
            labs = db.scalars(select(Lab).order_by(Lab.id)).all()
            if args.lab is not None:
                chosen = [lab for lab in labs if lab.name == args.lab]
                if not chosen:
                    return _fail(f"no lab named {args.lab!r} (labs are created with `gaitid users create`)")
            elif len(labs) == 1:
                chosen = list(labs)
            else:
                names = ", ".join(repr(lab.name) for lab in labs) or "none yet"
                return _fail(f"give --lab (labs: {names})")
            lab = chosen[0]
            rows = service.import_sets(
                db, lab.id, data, name=args.name, speed=args.speed, source=args.source, licence=args.licence
            )
            for row in rows:
                print(
                    f"normative set {row.id}: {row.name} · {row.speed} "
                    f"({row.n_corridors} corridors) in lab {lab.name!r}"
                )
            print(f"source: {rows[0].source}\nlicence: {rows[0].licence}")
    except (DomainError, CoreError) as exc:
        return _fail(exc.message)
    return 0


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    norms = sub.add_parser("norms", help="normative corridors")
    norms_sub = norms.add_subparsers(dest="norms_command", required=True)
    imp = norms_sub.add_parser(
        "import", help="import a normative file (Plug-in Gait layout): one set per walking speed"
    )
    imp.add_argument("file", help="e.g. Schwartz2008.json")
    imp.add_argument("--name", required=True, help="the set's name in the lab")
    imp.add_argument("--lab", help="lab name (needed when the database has several labs)")
    imp.add_argument("--speed", help="import only this speed (default: every speed in the file)")
    imp.add_argument("--source", help="credit text (filled in for known data sets, e.g. Schwartz2008)")
    imp.add_argument("--licence", help="licence text (filled in for known data sets)")
    imp.set_defaults(func=norms_import)
