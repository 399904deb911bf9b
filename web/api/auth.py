"""Login, logout, who am I, first-run setup, users (admin) and API tokens."""

from __future__ import annotations

from datetime import datetime
from typing import Literal

from fastapi import APIRouter, HTTPException, Path, Request, Response
from pydantic import BaseModel, ConfigDict, Field
from sqlalchemy import select

from web import auth, models, passwords
from web.deps import Admin, Ctx, Db, Viewer

router = APIRouter(prefix="/api/auth", tags=["auth"])
_USERNAME_PATTERN = r"^[A-Za-z0-9_.@-]+$"
Username = Field(min_length=1, max_length=64, pattern=_USERNAME_PATTERN)
UserPath = Path(min_length=1, max_length=64, pattern=_USERNAME_PATTERN)
Password = Field(min_length=1, max_length=256, description=f"at least {passwords.MIN_LENGTH} characters, not common, "
                 "not containing the user name (web.passwords)")


class Login(BaseModel):
    model_config = ConfigDict(extra="forbid")
    username: str = Field(min_length=1, max_length=64)
    password: str = Field(min_length=1, max_length=256)


class Setup(BaseModel):
    model_config = ConfigDict(extra="forbid")
    token: str = Field(min_length=1, max_length=200)
    username: str = Username
    password: str = Password


class MePublic(BaseModel):
    username: str
    role: str
    csrf_token: str | None


class SetupStatusPublic(BaseModel):
    needs_setup: bool = Field(description="no user yet: the page shows the first-run setup form")


class NewUser(BaseModel):
    model_config = ConfigDict(extra="forbid")
    username: str = Username
    password: str = Password
    role: Literal["viewer", "operator", "admin"]


class UserPublic(BaseModel):
    id: int
    username: str
    role: str
    disabled: bool
    created_at: datetime

    @classmethod
    def of(cls, user: models.User) -> UserPublic:
        return cls(id=user.id, username=user.username, role=user.role, disabled=user.disabled,
                   created_at=user.created_at)  # fmt: skip


class UserChange(BaseModel):
    """What an admin changes of a user: the role, enabled or disabled (a disabled user's sessions and API tokens
    end; they cannot log in until enabled again)."""

    model_config = ConfigDict(extra="forbid")
    role: Literal["viewer", "operator", "admin"] | None = None
    disabled: bool | None = None


class NewPassword(BaseModel):
    model_config = ConfigDict(extra="forbid")
    password: str = Password


class NewToken(BaseModel):
    model_config = ConfigDict(extra="forbid")
    name: str = Field(min_length=1, max_length=64)


class TokenPublic(BaseModel):
    id: int
    name: str
    created_at: datetime
    revoked: bool
    token: str | None = None  # only in the answer that made it


def _check_password(username: str, password: str) -> None:
    broken = passwords.problem(username, password)
    if broken:
        raise HTTPException(422, broken)


def _user(db, username: str) -> models.User:
    user = db.scalar(select(models.User).where(models.User.username == username))
    if user is None:
        raise HTTPException(404, f"username: no user {username!r}")
    return user


def _client(request: Request) -> str:
    return request.client.host if request.client else "unknown"


def _open_session(ctx, db, user: models.User, request: Request, response: Response) -> MePublic:
    """The cookie is Secure with ``secure_cookies``, or when the request came over HTTPS: directly, or said so by
    a trusted proxy's X-Forwarded-Proto (``trusted_proxies``: the app believes no other)."""
    token, csrf = auth.new_session(db, user, ctx.settings.session_ttl_s)
    secure = ctx.settings.secure_cookies or request.url.scheme == "https"
    response.set_cookie(auth.SESSION_COOKIE, token, max_age=int(ctx.settings.session_ttl_s), httponly=True,
                        samesite="strict", secure=secure, path="/")  # fmt: skip
    return MePublic(username=user.username, role=user.role, csrf_token=csrf)


@router.post("/login", responses={401: {"description": "wrong user name or password"}, 429: {}})
def login(body: Login, request: Request, response: Response, ctx: Ctx, db: Db) -> MePublic:
    address = _client(request)
    wait = ctx.limiter.attempt(body.username, address)  # recorded before the password is checked
    if wait > 0:
        raise HTTPException(429, f"too many failed logins from {address}: try again in {wait:.0f} s",
                            headers={"Retry-After": str(int(wait) + 1)})  # fmt: skip
    user = auth.authenticate(db, body.username, body.password)
    if user is None:
        raise HTTPException(401, "username or password: wrong (or the account is disabled)")
    ctx.limiter.succeeded(body.username, address)
    return _open_session(ctx, db, user, request, response)


@router.post("/logout", status_code=204)
def logout(request: Request, response: Response, ctx: Ctx, db: Db, _who: Viewer) -> None:
    cookie = request.cookies.get(auth.SESSION_COOKIE)
    if cookie:
        auth.end_session(db, cookie)
        ctx.auth_cache.clear_after_commit(db)
    response.delete_cookie(auth.SESSION_COOKIE, path="/")


@router.get("/me")
def me(who: Viewer) -> MePublic:
    return MePublic(username=who.username, role=who.role, csrf_token=who.csrf_token)


@router.get("/status")
def status(ctx: Ctx, db: Db) -> SetupStatusPublic:
    """Whether the app still waits for its first admin (the page then shows the setup form)."""
    return SetupStatusPublic(needs_setup=auth.user_count(db) == 0)


@router.post("/setup", responses={403: {"description": "wrong, used or expired first-run token"},
                                  422: {"description": "the password rule broken, named"}})
def setup(body: Setup, request: Request, response: Response, ctx: Ctx, db: Db) -> MePublic:
    if auth.user_count(db) == 0 and ctx.first_run.expired:
        raise HTTPException(403, "token: the first-run token has expired (first_run_token_ttl_s): restart the app "
                                 "for a new one (it is printed at start)")  # fmt: skip
    if auth.user_count(db) > 0 or not ctx.first_run.matches(body.token):
        raise HTTPException(403, "token: wrong or already used first-run token (it is printed once at start)")
    _check_password(body.username, body.password)  # before the token is used: a refused password keeps it
    if not ctx.first_run.redeem(body.token):  # another request used it meanwhile
        raise HTTPException(403, "token: wrong or already used first-run token (it is printed once at start)")
    user = auth.create_user(db, body.username, body.password, "admin")
    return _open_session(ctx, db, user, request, response)


@router.get("/users")
def list_users(db: Db, _who: Admin) -> list[UserPublic]:
    return [UserPublic.of(u) for u in db.scalars(select(models.User).order_by(models.User.id))]


@router.post("/users", status_code=201, responses={409: {"description": "user name taken"},
                                                   422: {"description": "the password rule broken, named"}})
def add_user(body: NewUser, db: Db, _who: Admin) -> UserPublic:
    if db.scalar(select(models.User).where(models.User.username == body.username)) is not None:
        raise HTTPException(409, f"username: {body.username!r} already exists")
    _check_password(body.username, body.password)
    return UserPublic.of(auth.create_user(db, body.username, body.password, body.role))


@router.patch("/users/{username}", responses={404: {}, 409: {"description": "would leave no enabled admin"}})
def change_user(body: UserChange, ctx: Ctx, db: Db, _who: Admin, username: str = UserPath) -> UserPublic:
    """Change a user's role, or disable / enable them. Disabling ends their sessions and revokes their API tokens
    at once. The last enabled admin can be neither demoted nor disabled (nobody could manage users then)."""
    user = _user(db, username)
    was_admin = user.role == "admin" and not user.disabled
    if body.role is not None:
        user.role = body.role
    if body.disabled is not None:
        user.disabled = body.disabled
    db.flush()
    if was_admin and (user.role != "admin" or user.disabled) and auth.enabled_admins(db) == 0:
        raise HTTPException(409, f"username: {username!r} is the last enabled admin: make another admin first")
    if user.disabled:
        auth.end_credentials(db, user.id)
    ctx.auth_cache.clear_after_commit(db)  # the stop's cache must not keep an old role or a disabled user
    return UserPublic.of(user)


@router.post("/users/{username}/password", status_code=204,
             responses={404: {}, 422: {"description": "the password rule broken, named"}})
def reset_password(body: NewPassword, request: Request, ctx: Ctx, db: Db, _who: Admin,
                   username: str = UserPath) -> None:  # fmt: skip
    """Set a user's password (an admin's reset): their other sessions end, their API tokens stay."""
    user = _user(db, username)
    _check_password(user.username, body.password)
    user.password_hash = auth.hash_password(body.password)
    auth.end_credentials(db, user.id, keep_session=request.cookies.get(auth.SESSION_COOKIE), tokens=False)
    ctx.auth_cache.clear_after_commit(db)


@router.get("/tokens")
def list_tokens(db: Db, who: Viewer) -> list[TokenPublic]:
    rows = db.scalars(select(models.ApiToken).where(models.ApiToken.user_id == who.user_id))
    return [TokenPublic(id=t.id, name=t.name, created_at=t.created_at, revoked=t.revoked) for t in rows]


@router.post("/tokens", status_code=201)
def add_token(body: NewToken, db: Db, who: Viewer) -> TokenPublic:
    """An API token acting as you (your role); the token is shown in this answer only."""
    row, token = auth.new_api_token(db, who.user_id, body.name)
    return TokenPublic(id=row.id, name=row.name, created_at=row.created_at, revoked=False, token=token)


@router.delete("/tokens/{token_id}", status_code=204, responses={404: {}})
def revoke_token(ctx: Ctx, db: Db, who: Viewer, token_id: int = Path(ge=1, le=2**31 - 1)) -> None:
    row = db.get(models.ApiToken, token_id)
    if row is None or row.user_id != who.user_id:
        raise HTTPException(404, f"token_id: no token {token_id} of yours")
    row.revoked = True
    ctx.auth_cache.clear_after_commit(db)  # the cache holds digests only: forget them all
