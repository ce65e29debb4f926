"""The browser viewer: static pages and assets from web/, viser's client, the replay route."""

from app.web.routes import router

__all__ = ["router"]
