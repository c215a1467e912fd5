"""Browser-facing defences, applied to every request before a route runs.

- Cross-origin requests are refused (403) unless their Origin is the
  coordinator's own or in `Settings.cors_origins`; allowed origins get CORS
  headers and preflight answers. Refusing matters even for "simple" requests:
  a browser sends a cross-site text/plain or multipart POST without asking
  first, and CORS headers alone would only hide the answer, not stop the job.
- Writes (POST, PUT, PATCH, DELETE) carry a JSON, multipart or octet-stream
  body (415 otherwise: text/plain and form-urlencoded are what a cross-site
  form can send), and a bearer token (enforced by api/deps.py) or, where no
  tokens are configured, the X-Snell-Request header, which no page can add to
  a cross-site request without a preflight.
- With no tokens configured (a developer's loopback coordinator) the Host
  must be a loopback name, which stops DNS rebinding from reaching it; unless
  the operator said --insecure, which serves any Host.
- Every response says nosniff and no-referrer; the viewer's pages get the
  Content-Security-Policy of contract 3d and may not be framed.
"""
from starlette.datastructures import Headers, MutableHeaders
from starlette.responses import Response
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from .errors import error_response

CSP = ("default-src 'self'; script-src 'self'; style-src 'self'; img-src 'self' blob: data:; "
       "connect-src 'self'; worker-src 'self' blob:; object-src 'none'; base-uri 'none'; "
       "form-action 'self'; frame-ancestors 'none'")
WRITE_METHODS = {"POST", "PUT", "PATCH", "DELETE"}
BODY_TYPES = {"application/json", "multipart/form-data", "application/octet-stream"}
CSRF_HEADER = "x-snell-request"
CORS_HEADERS = "Authorization, Content-Type, Last-Event-ID, X-Snell-Request"
LOOPBACK_HOSTS = {"127.0.0.1", "localhost", "[::1]", "::1"}
# FastAPI's interactive docs load their script from a CDN; they are not the viewer.
DOC_PATHS = ("/docs", "/redoc", "/openapi.json")


def host_name(host: str) -> str:
    """The name of a Host header value, without its port."""
    if host.startswith("["):
        return host.split("]", 1)[0] + "]"
    return host.rsplit(":", 1)[0] if host.count(":") == 1 else host


class SecurityMiddleware:
    def __init__(self, app: ASGIApp, cors_origins: list[str], tokens, insecure: bool = False):
        self.app, self.tokens, self.insecure = app, tokens, insecure
        self.allowed = {o.rstrip("/") for o in cors_origins}

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        headers = Headers(scope=scope)
        refusal, cors_origin = self._check(scope, headers)
        path = scope["path"]

        async def send_with_headers(message: Message) -> None:
            if message["type"] == "http.response.start":
                h = MutableHeaders(scope=message)
                h["X-Content-Type-Options"] = "nosniff"
                h["Referrer-Policy"] = "no-referrer"
                if cors_origin:
                    h["Access-Control-Allow-Origin"] = cors_origin
                    h["Access-Control-Expose-Headers"] = "Retry-After, Content-Disposition"
                    h.append("Vary", "Origin")
                if path.startswith("/api/"):
                    h.setdefault("Cache-Control", "no-store")
                elif not path.startswith(DOC_PATHS):
                    h["Content-Security-Policy"] = CSP
                    h["X-Frame-Options"] = "DENY"
                    h["Cross-Origin-Opener-Policy"] = "same-origin"
            await send(message)

        if refusal is not None:
            return await refusal(scope, receive, send_with_headers)
        if cors_origin and scope["method"] == "OPTIONS" and "access-control-request-method" in headers:
            return await self._preflight(cors_origin)(scope, receive, send_with_headers)
        await self.app(scope, receive, send_with_headers)

    def _check(self, scope: Scope, headers: Headers):
        """(a response refusing the request, or None; the allowed cross origin, or "")."""
        host = headers.get("host", "")
        open_mode = not self.tokens.current().configured  # with tokens, a write without one is a 401
        if open_mode and not self.insecure and host_name(host).lower() not in LOOPBACK_HOSTS:
            return error_response(403, "Host", f"Host {host!r} is not a loopback name, and this coordinator "
                                               "has no tokens configured"), ""
        origin = headers.get("origin")
        cors_origin = ""
        if origin is not None and origin != f"{scope['scheme']}://{host}":
            if origin.rstrip("/") not in self.allowed:
                return error_response(403, "Origin", f"cross-origin requests from {origin} are refused "
                                                     "(allow an origin with --cors-origins)"), ""
            cors_origin = origin
        if scope["method"] in WRITE_METHODS and scope["path"].startswith("/api/"):
            content_type = headers.get("content-type", "").split(";", 1)[0].strip().lower()
            if content_type and content_type not in BODY_TYPES:
                return error_response(415, "Content-Type", f"{content_type} is not accepted; send "
                                                           "application/json or multipart/form-data"), cors_origin
            if open_mode and "authorization" not in headers and CSRF_HEADER not in headers:
                return error_response(403, "Authorization", "a write needs a bearer token or the "
                                                            "X-Snell-Request header"), cors_origin
        return None, cors_origin

    @staticmethod
    def _preflight(origin: str) -> Response:
        return Response(status_code=204, headers={
            "Access-Control-Allow-Origin": origin, "Access-Control-Allow-Methods": "GET, HEAD, POST, DELETE",
            "Access-Control-Allow-Headers": CORS_HEADERS, "Access-Control-Max-Age": "600", "Vary": "Origin"})
