"""Who is calling: bearer tokens, stored as their SHA-256, each with a principal and a role.

The token store is read from Settings: `tokens_file` (a JSON file) and/or
`tokens` (the same JSON as text, e.g. from SNELL_TOKENS in a Kubernetes
Secret). Its shape:

    {"tokens": [{"principal": "alice", "role": "user", "sha256": "<hex>"}, ...]}

Roles: `user` submits jobs and sees only its own; `admin` sees every job and
the workers; `worker` may call the TileQueue gRPC service and nothing else.
A token is "snell_" followed by 43 URL-safe characters (256 random bits), so a
plain SHA-256 is enough to store it: there is nothing to brute-force.
`snell-token` (tokens.py) creates tokens and adds their hashes to a file.
"""
import enum
import hashlib
import hmac
import json
import logging
import os
import time
from dataclasses import dataclass
from pathlib import Path

log = logging.getLogger("snell.auth")

TOKEN_PREFIX = "snell_"


class Role(str, enum.Enum):
    USER = "user"
    ADMIN = "admin"
    WORKER = "worker"


@dataclass(frozen=True)
class Principal:
    name: str
    role: Role

    @property
    def is_admin(self) -> bool:
        return self.role is Role.ADMIN


def token_hash(token: str) -> str:
    return hashlib.sha256(token.encode()).hexdigest()


class TokenStore:
    """Token hashes by value; verify() is a dictionary lookup of the presented token's hash."""

    def __init__(self, entries: list[dict]):
        self._by_hash: dict[str, Principal] = {}
        for i, e in enumerate(entries):
            try:
                sha, principal, role = e["sha256"].lower(), e["principal"], Role(e["role"])
            except (KeyError, ValueError, AttributeError) as err:
                raise ValueError(f"tokens[{i}]: needs sha256, principal and role (user, admin or worker): {err}")
            if len(sha) != 64 or not principal:
                raise ValueError(f"tokens[{i}]: sha256 must be 64 hex digits and principal non-empty")
            self._by_hash[sha] = Principal(principal, role)

    @classmethod
    def load(cls, tokens_file: Path | None, tokens_json: str = "") -> "TokenStore":
        entries: list[dict] = []
        if tokens_file is not None:
            entries += json.loads(Path(tokens_file).read_text()).get("tokens", [])
        if tokens_json:
            entries += json.loads(tokens_json).get("tokens", [])
        return cls(entries)

    @property
    def configured(self) -> bool:
        return bool(self._by_hash)

    def verify(self, token: str | None) -> Principal | None:
        """The principal of a presented token, or None. Constant-time in the token's content."""
        if not token:
            return None
        presented = token_hash(token)
        for sha, principal in self._by_hash.items():
            if hmac.compare_digest(sha, presented):
                return principal
        return None


# Who calls when no token is configured at all: only allowed on loopback binds
# (or with --insecure), where the coordinator is a developer's own.
ANONYMOUS = Principal("anonymous", Role.ADMIN)


class TokenSource:
    """The token store of Settings, read again when the tokens file changes
    (checked at most once per `recheck_s`), so tokens can be added or revoked
    without a restart. A file that no longer parses keeps the last good store."""

    def __init__(self, tokens_file: Path | None, tokens_json: str = "", recheck_s: float = 1.0):
        self.file, self.json, self.recheck_s = tokens_file, tokens_json, recheck_s
        self._stamp = self._file_stamp()
        self._store = TokenStore.load(tokens_file, tokens_json)  # a bad file at start is an error
        self._checked = time.monotonic()

    def _file_stamp(self) -> tuple | None:
        try:
            st = os.stat(self.file) if self.file else None
        except OSError:
            return None
        return (st.st_mtime_ns, st.st_size, st.st_ino) if st else None

    def current(self) -> TokenStore:
        now = time.monotonic()
        if self.file is not None and now - self._checked >= self.recheck_s:
            self._checked = now
            stamp = self._file_stamp()
            if stamp != self._stamp:
                self._stamp = stamp
                try:
                    self._store = TokenStore.load(self.file, self.json)
                    log.info("tokens reloaded from %s", self.file)
                except (OSError, ValueError) as e:
                    log.error("tokens file %s not reloaded, keeping the previous tokens: %s", self.file, e)
        return self._store


def bearer(header_value: str | None) -> str | None:
    """The token of an `Authorization: Bearer <token>` header value, or None."""
    if not header_value:
        return None
    scheme, _, token = header_value.partition(" ")
    return token.strip() or None if scheme.lower() == "bearer" else None
