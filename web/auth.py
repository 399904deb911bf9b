"""Users, sessions, API tokens, CSRF and login rate limiting.

* Passwords are hashed with argon2id (``argon2-cffi``'s defaults: memory-hard), never stored or logged in clear.
* A login makes a session: a random token in an HttpOnly, SameSite=Strict cookie; only its SHA-256 is stored, with
  an expiry (``session_ttl_s``). Each session has a CSRF token the page sends back in ``X-CSRF-Token`` on every
  request that changes something; a request authenticated by the cookie without it is refused.
* API tokens (``Authorization: Bearer ...``) for scripts: also stored as SHA-256 only, shown once when made; they
  need no CSRF token (a browser never sends them by itself).
* Roles: ``viewer`` watches; ``operator`` also commands vehicles and edits missions; ``admin`` also manages users.
* Logins are limited per (user name, client address), with back-off, and per address (``LoginLimiter``); at most
  ``ARGON2_CONCURRENCY`` password checks (64 MiB each) run at once.
* First admin: ``admin_user`` / ``admin_password`` from the settings, or, when neither is set and there is no user
  yet, a first-run token printed once on the console, exchanged at ``POST /api/auth/setup`` for the admin account.
"""

from __future__ import annotations

import hashlib
import secrets
import threading
import time
from collections import deque
from dataclasses import dataclass
from datetime import UTC, datetime, timedelta

from argon2 import PasswordHasher
from argon2.exceptions import InvalidHashError, VerificationError
from sqlalchemy import event, select
from sqlalchemy.orm import Session as DbSession

from web import models

ROLES = ("viewer", "operator", "admin")
_RANK = {role: rank for rank, role in enumerate(ROLES)}
SESSION_COOKIE = "usv_session"
CSRF_HEADER = "X-CSRF-Token"
_hasher = PasswordHasher()
#: password checks (argon2id: 64 MiB and tens of ms each) running at once; more wait their turn
ARGON2_CONCURRENCY = 2
_argon2_slots = threading.BoundedSemaphore(ARGON2_CONCURRENCY)


def now_utc() -> datetime:
    return datetime.now(UTC).replace(tzinfo=None)  # stored naive, always UTC


def digest(token: str) -> str:
    return hashlib.sha256(token.encode()).hexdigest()


def hash_password(password: str) -> str:
    with _argon2_slots:
        return _hasher.hash(password)


def check_password(password_hash: str, password: str) -> bool:
    try:
        with _argon2_slots:
            return _hasher.verify(password_hash, password)
    except (VerificationError, InvalidHashError):
        return False


def role_at_least(role: str, needed: str) -> bool:
    return _RANK.get(role, -1) >= _RANK[needed]


@dataclass(frozen=True)
class Principal:
    """Who is asking: the user, their role, and whether the request came with the session cookie (needs CSRF)."""

    user_id: int
    username: str
    role: str
    via_cookie: bool
    csrf_token: str | None = None
    expires_at: datetime | None = None  # the session's end (UTC, naive); None for an API token


def create_user(db: DbSession, username: str, password: str, role: str) -> models.User:
    if role not in ROLES:
        raise ValueError(f"role: must be one of {', '.join(ROLES)}, got {role!r}")
    user = models.User(username=username, password_hash=hash_password(password), role=role, created_at=now_utc(),
                       disabled=False)  # fmt: skip
    db.add(user)
    db.flush()
    return user


def end_credentials(db: DbSession, user_id: int, *, keep_session: str | None = None, tokens: bool = True) -> int:
    """End the user's sessions (but ``keep_session``, a cookie token) and, with ``tokens``, revoke their API tokens;
    the number of sessions ended. The caller also clears the ``PrincipalCache``."""
    kept = digest(keep_session) if keep_session else None
    ended = 0
    for row in db.scalars(select(models.Session).where(models.Session.user_id == user_id)):
        if row.token_hash != kept:
            db.delete(row)
            ended += 1
    if tokens:
        for token in db.scalars(select(models.ApiToken).where(models.ApiToken.user_id == user_id)):
            token.revoked = True
    return ended


def enabled_admins(db: DbSession) -> int:
    return len(db.scalars(select(models.User.id).where(models.User.role == "admin", models.User.disabled.is_(False)))
               .all())  # fmt: skip


def user_count(db: DbSession) -> int:
    return len(db.scalars(select(models.User.id)).all())


def authenticate(db: DbSession, username: str, password: str) -> models.User | None:
    user = db.scalar(select(models.User).where(models.User.username == username))
    if user is None:
        hash_password(password)  # same work as a real check: no timing hint that the name does not exist
        return None
    if user.disabled or not check_password(user.password_hash, password):
        return None
    return user


def new_session(db: DbSession, user: models.User, ttl_s: float) -> tuple[str, str]:
    """A session for ``user``: (cookie token, CSRF token)."""
    token, csrf = secrets.token_urlsafe(32), secrets.token_urlsafe(24)
    now = now_utc()
    db.add(models.Session(token_hash=digest(token), csrf_token=csrf, user_id=user.id, created_at=now,
                          expires_at=now + timedelta(seconds=ttl_s)))  # fmt: skip
    return token, csrf


def session_principal(db: DbSession, token: str) -> Principal | None:
    row = db.scalar(select(models.Session).where(models.Session.token_hash == digest(token)))
    if row is None or row.expires_at <= now_utc():
        return None
    user = db.get(models.User, row.user_id)
    if user is None or user.disabled:
        return None
    return Principal(user.id, user.username, user.role, via_cookie=True, csrf_token=row.csrf_token,
                     expires_at=row.expires_at)  # fmt: skip


def end_session(db: DbSession, token: str) -> None:
    row = db.scalar(select(models.Session).where(models.Session.token_hash == digest(token)))
    if row is not None:
        db.delete(row)


def new_api_token(db: DbSession, user_id: int, name: str) -> tuple[models.ApiToken, str]:
    token = "usv_" + secrets.token_urlsafe(32)
    row = models.ApiToken(name=name, token_hash=digest(token), user_id=user_id, created_at=now_utc(), revoked=False)
    db.add(row)
    db.flush()
    return row, token


def token_principal(db: DbSession, token: str) -> Principal | None:
    row = db.scalar(select(models.ApiToken).where(models.ApiToken.token_hash == digest(token)))
    if row is None or row.revoked:
        return None
    user = db.get(models.User, row.user_id)
    if user is None or user.disabled:
        return None
    return Principal(user.id, user.username, user.role, via_cookie=False)


class LoginLimiter:
    """Failed logins limited per (user name, client address), with back-off, and per address over all names.

    ``attempt`` records the attempt *before* the password is checked, under one lock, so concurrent attempts cannot
    all pass the check: at most ``per_minute`` per (user, address) and ``4 * per_minute`` per address in any 60 s
    window. A (user, address) that reaches its limit is locked out for 60 s, doubled at each lockout in a row (at
    most ``MAX_LOCKOUT_S``); a success clears it. Wrong passwords from one address never lock the user out from
    another address.
    """

    WINDOW_S = 60.0
    MAX_LOCKOUT_S = 900.0
    MAX_KEYS = 100_000

    def __init__(self, per_minute: int, clock=time.monotonic) -> None:
        self.per_minute = per_minute
        self._clock = clock
        self._attempts: dict[str, deque[float]] = {}
        self._locked_until: dict[str, float] = {}
        self._lockouts: dict[str, int] = {}  # lockouts in a row, for the back-off
        self._lock = threading.Lock()

    def attempt(self, username: str, address: str) -> float:
        """0 and the attempt is recorded (as failed until ``succeeded``), or the seconds to wait before another."""
        pair, per_address = f"{address} {username}", address
        now = self._clock()
        with self._lock:
            if len(self._attempts) > self.MAX_KEYS:
                self._forget_old(now)
            wait = self._locked_until.get(pair, 0.0) - now
            for key, most in ((pair, self.per_minute), (per_address, 4 * self.per_minute)):
                window = self._window(key, now)
                if len(window) >= most:
                    wait = max(wait, window[0] + self.WINDOW_S - now)
                    if key == pair and self._locked_until.get(pair, 0.0) <= now:
                        strikes = self._lockouts.get(pair, 0)
                        self._lockouts[pair] = strikes + 1
                        lockout = min(self.WINDOW_S * 2**strikes, self.MAX_LOCKOUT_S)
                        self._locked_until[pair] = now + lockout
                        wait = max(wait, lockout)
            if wait > 0:
                return wait
            self._attempts.setdefault(pair, deque()).append(now)
            self._attempts.setdefault(per_address, deque()).append(now)
            return 0.0

    def succeeded(self, username: str, address: str) -> None:
        """The recorded attempt was right: the (user, address) starts afresh; the address's count loses it."""
        pair = f"{address} {username}"
        with self._lock:
            self._attempts.pop(pair, None)
            self._locked_until.pop(pair, None)
            self._lockouts.pop(pair, None)
            window = self._attempts.get(address)
            if window:
                window.pop()

    def _window(self, key: str, now: float) -> deque[float]:
        window = self._attempts.setdefault(key, deque())
        while window and window[0] <= now - self.WINDOW_S:
            window.popleft()
        return window

    def _forget_old(self, now: float) -> None:
        for key in [k for k, w in self._attempts.items() if not w or w[-1] <= now - self.WINDOW_S]:
            if self._locked_until.get(key, 0.0) <= now:
                self._attempts.pop(key, None)
                self._locked_until.pop(key, None)
                self._lockouts.pop(key, None)


class PrincipalCache:
    """Who each recently seen credential (digest of a session cookie or API token, kept apart by kind) is, held in
    memory for ``ttl_s`` but never past the session's own expiry, so the emergency stop can authenticate without the
    database or a thread pool.

    Ending a credential clears the cache at once and again when the change commits (``clear_after_commit``), and
    ``put`` keeps nothing looked up before the last clear (``generation``): a lookup racing a logout, a revocation
    or a disabled user cannot put the old answer back."""

    def __init__(self, ttl_s: float = 60.0) -> None:
        self.ttl_s = ttl_s
        self._entries: dict[str, tuple[Principal, float]] = {}
        self._lock = threading.Lock()
        self.generation = 0  # counts clears; read it before a lookup, give it to ``put``

    @staticmethod
    def _key(credential: str, via_cookie: bool) -> str:
        return digest(("cookie " if via_cookie else "token ") + credential)

    def put(self, credential: str, who: Principal, generation: int) -> None:
        """Keep ``who`` for ``credential`` (its kind is ``who.via_cookie``), unless the cache was cleared since
        ``generation`` was read."""
        with self._lock:
            if generation != self.generation:
                return
            if len(self._entries) > 10_000:
                self._entries.clear()
            self._entries[self._key(credential, who.via_cookie)] = (who, time.monotonic() + self.ttl_s)

    def get(self, credential: str, via_cookie: bool) -> Principal | None:
        """Who ``credential`` sent as a session cookie (``via_cookie``) or as an API token is, if known and current."""
        with self._lock:
            entry = self._entries.get(self._key(credential, via_cookie))
        if entry is None or entry[1] < time.monotonic():
            return None
        who = entry[0]
        if who.expires_at is not None and who.expires_at <= now_utc():
            return None
        return who

    def clear(self) -> None:
        with self._lock:
            self._entries.clear()
            self.generation += 1

    def clear_after_commit(self, db: DbSession) -> None:
        """Clear now and again once ``db``'s transaction commits (a lookup in between read the old rows)."""
        self.clear()
        event.listen(db, "after_commit", lambda _session: self.clear(), once=True)


class FirstRun:
    """The one-time setup token, made when the app starts with no user and no admin password configured; it lasts
    ``ttl_s`` (``first_run_token_ttl_s``), then only a restart makes a new one."""

    def __init__(self, ttl_s: float = 24 * 3600.0, clock=time.monotonic) -> None:
        self.ttl_s = ttl_s
        self._clock = clock
        self.token: str | None = None
        self._expires = 0.0

    def issue(self) -> str:
        self.token = secrets.token_urlsafe(18)
        self._expires = self._clock() + self.ttl_s
        return self.token

    @property
    def expired(self) -> bool:
        """A token was issued, is unused and its time is up."""
        return self.token is not None and self._clock() >= self._expires

    def matches(self, token: str) -> bool:
        """The token is the one issued, not used yet and not expired (it stays unused)."""
        return self.token is not None and not self.expired and secrets.compare_digest(self.token, token)

    def redeem(self, token: str) -> bool:
        ok = self.matches(token)
        if ok:
            self.token = None
        return ok


__all__ = [
    "CSRF_HEADER", "ROLES", "SESSION_COOKIE", "FirstRun", "LoginLimiter", "Principal", "PrincipalCache",
    "authenticate", "create_user", "enabled_admins", "end_credentials", "end_session", "new_api_token",
    "new_session", "role_at_least",
    "session_principal", "token_principal", "user_count",
]  # fmt: skip
