"""The `gaitid` command line: serve, worker, db, analyze, demo, users, tokens."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence


def _serve(args: argparse.Namespace) -> int:
    import logging

    import uvicorn

    from app.accounts_cli import first_start
    from app.db import make_engine
    from app.main import create_app
    from app.migrate import SchemaOutdatedError, check_schema
    from app.settings import get_settings

    settings = get_settings()
    host, port = args.host or settings.host, args.port or settings.port
    engine = make_engine(settings.resolved_database_url)
    try:
        check_schema(engine)
    except SchemaOutdatedError as exc:
        print(f"gaitid serve: {exc}", file=sys.stderr)
        return 2
    finally:
        engine.dispose()
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    first_start(settings, demo=not args.no_demo, base_url=f"http://{host}:{port}")
    uvicorn.run(create_app(settings), host=host, port=port)
    return 0


def _db_upgrade(args: argparse.Namespace) -> int:
    from app.migrate import upgrade

    upgrade()
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="gaitid", description="gait analysis service")
    sub = parser.add_subparsers(dest="command", required=True)

    serve = sub.add_parser("serve", help="start the web service (with the embedded worker)")
    serve.add_argument("--host")
    serve.add_argument("--port", type=int)
    serve.add_argument("--no-demo", action="store_true", help="on first start, do not create the demo trial")
    serve.set_defaults(func=_serve)

    db = sub.add_parser("db", help="database schema")
    db_sub = db.add_subparsers(dest="db_command", required=True)
    db_sub.add_parser("upgrade", help="apply Alembic migrations").set_defaults(func=_db_upgrade)

    from app import accounts_cli

    accounts_cli.register(sub)

    from app.commands import analysis_cli

    analysis_cli.register(sub)

    from app.norms import cli as norms_cli

    norms_cli.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return int(args.func(args))


if __name__ == "__main__":
    sys.exit(main())
