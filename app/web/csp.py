"""Content-Security-Policy headers for the viewer pages and viser's static client.

Every page is same-origin only: scripts from us, `fetch`/XHR/WebSocket to us (`connect-src 'self'`),
frames from us. viser's client reads `playbackPath` from its URL and runs code that arrives in
recordings, so its page additionally may fetch only from our origin: a `?playbackPath=` pointing
at another origin is refused by the browser (a CSP violation), as is a WebSocket elsewhere.
"""

from __future__ import annotations

import base64
import hashlib
import re
from functools import lru_cache
from pathlib import Path

_COMMON = (
    "default-src 'none'",
    "img-src 'self' data: blob:",
    "font-src 'self' data:",
    "media-src 'self' blob:",
    "base-uri 'none'",
    "object-src 'none'",
)

# Our pages: no inline script at all; plotly sets inline styles (CSSOM), hence 'unsafe-inline' styles.
PAGE_CSP = "; ".join(
    (
        *_COMMON,
        "connect-src 'self'",
        "script-src 'self'",
        "style-src 'self' 'unsafe-inline'",
        "frame-src 'self'",
        "worker-src 'self'",
        "form-action 'self'",
        "frame-ancestors 'none'",
    )
)

_INLINE_SCRIPT = re.compile(r"<script(?![^>]*\bsrc=)[^>]*>(.*?)</script>", re.DOTALL | re.IGNORECASE)


def inline_script_hashes(html: str) -> list[str]:
    """CSP source expressions `'sha256-...'` for every inline `<script>` of `html`."""
    return [
        "'sha256-" + base64.b64encode(hashlib.sha256(body.encode()).digest()).decode() + "'"
        for body in _INLINE_SCRIPT.findall(html)
    ]


@lru_cache(maxsize=4)
def viser_csp(index_html: Path) -> str:
    """The policy for viser's single-file client: its inline loader is allowed by hash, and the
    module it unpacks (zstd via WebAssembly) is trusted through 'strict-dynamic'."""
    hashes = " ".join(inline_script_hashes(index_html.read_text(encoding="utf-8")))
    return "; ".join(
        (
            *_COMMON,
            # data:/blob: are the client's own embedded WebAssembly and environment map, not network.
            "connect-src 'self' data: blob:",
            f"script-src {hashes} 'strict-dynamic' 'wasm-unsafe-eval'",
            "style-src 'self' 'unsafe-inline'",
            "worker-src 'self' blob:",
            "frame-src 'none'",
            "form-action 'none'",
            "frame-ancestors 'self'",
        )
    )
