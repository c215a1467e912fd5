"""snell-token: create an API or worker token and add its hash to a tokens file.

    snell-token create --principal alice --role user --file tokens.json

prints the token once (only its SHA-256 is stored). The coordinator reads the
file named by --tokens-file / SNELL_TOKENS_FILE (see core/auth.py)."""
import argparse
import json
import os
import secrets
import sys
from pathlib import Path

from .core.auth import TOKEN_PREFIX, Role, token_hash


def new_token() -> str:
    return TOKEN_PREFIX + secrets.token_urlsafe(32)


def add_token(path: Path, principal: str, role: Role, token: str | None = None) -> str:
    """Add a token for principal to the file (created 0600 if missing); returns the token."""
    token = token or new_token()
    data = json.loads(path.read_text()) if path.exists() else {"tokens": []}
    data.setdefault("tokens", []).append({"principal": principal, "role": role.value, "sha256": token_hash(token)})
    tmp = path.with_name(path.name + ".tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w") as f:
        json.dump(data, f, indent=2)
    os.replace(tmp, path)
    return token


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="snell-token", description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="command", required=True)
    c = sub.add_parser("create", help="create a token, add its hash to FILE, print the token")
    c.add_argument("--principal", required=True)
    c.add_argument("--role", required=True, choices=[r.value for r in Role])
    c.add_argument("--file", required=True, type=Path)
    args = p.parse_args(argv)
    print(add_token(args.file, args.principal, Role(args.role)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
