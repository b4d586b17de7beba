"""The language labkit speaks: English, or Brazilian Portuguese (the handouts' language).

Every message a user can meet (errors, check feedback and hints, readouts, reports, the
command line's help and errors) is written in English in the code and goes through
:func:`_`, which looks it up in ``labkit/locale/<lang>/LC_MESSAGES/labkit.mo`` (compiled
from the ``.po`` catalog beside it; ``python -m labkit course catalogs`` updates the catalog
from the code and compiles it). The language is read at each call, so a notebook may choose
it in its first cell:

1. ``LABKIT_LANG`` (``pt_BR`` or ``en``), then
2. the locale (``LC_ALL``, ``LC_MESSAGES``, ``LANG``: ``pt_BR.UTF-8`` gives Portuguese).

Messages with values are templates filled after the look-up, so a translator sees the
placeholders: ``_("{path}: no such board file").format(path=path)``. Numbers keep the
decimal point in both languages (the handouts' listings do).
"""

from __future__ import annotations

import gettext
import os
import warnings
from contextlib import contextmanager
from functools import lru_cache
from pathlib import Path

#: Where the catalogs live.
LOCALES = Path(__file__).with_name("locale")
#: The gettext domain of labkit's own messages.
DOMAIN = "labkit"
#: The languages labkit speaks; the first is the source language of the code.
LANGUAGES = ("en", "pt_BR")
_ALIASES = {"en": "en", "english": "en", "c": "en", "posix": "en", "pt": "pt_BR",
            "pt_br": "pt_BR", "portuguese": "pt_BR"}


def _code(value: str) -> str | None:
    """``pt_BR.UTF-8`` -> ``pt_BR``; ``en_US`` -> ``en``; None for a language labkit lacks."""
    v = value.split(".")[0].split("@")[0].strip().lower().replace("-", "_")
    if v in _ALIASES:
        return _ALIASES[v]
    if v.startswith("pt"):
        return "pt_BR"
    if v.startswith("en"):
        return "en"
    return None


_speaking: list[str] = []


@contextmanager
def speaking(lang: str):
    """Messages in ``lang`` inside the block, whatever ``LABKIT_LANG`` says: the virtual
    firmware's protocol replies are English, as the C firmware's are."""
    _speaking.append(lang)
    try:
        yield
    finally:
        _speaking.pop()


def language() -> str:
    """The language of labkit's messages now: ``LABKIT_LANG``, then the locale, then English."""
    if _speaking:
        return _speaking[-1]
    chosen = os.environ.get("LABKIT_LANG", "").strip()
    if chosen:
        code = _code(chosen)
        if code is None:
            _warn_unknown(chosen)
            return "en"
        return code
    for var in ("LC_ALL", "LC_MESSAGES", "LANG"):
        value = os.environ.get(var, "").strip()
        if value:
            return _code(value) or "en"
    return "en"


@lru_cache(maxsize=None)
def _warn_unknown(value: str) -> None:
    warnings.warn(f"LABKIT_LANG={value!r}: labkit speaks {', '.join(LANGUAGES)}; "
                  "using English", stacklevel=3)


@lru_cache(maxsize=None)
def translations(lang: str) -> gettext.NullTranslations:
    """The compiled catalog of ``lang`` (English: the messages as written)."""
    if lang == LANGUAGES[0]:
        return gettext.NullTranslations()
    mo = LOCALES / lang / "LC_MESSAGES" / f"{DOMAIN}.mo"
    try:
        with open(mo, "rb") as f:
            return gettext.GNUTranslations(f)
    except OSError as exc:
        raise RuntimeError(f"{mo}: labkit's {lang} catalog is missing ({exc.strerror}); "
                           "reinstall labkit") from None


def _(message: str) -> str:
    """``message`` in the current language (itself when the catalog lacks it)."""
    return translations(language()).gettext(message)


def ngettext(singular: str, plural: str, n: int) -> str:
    """The singular or plural of a message, in the current language (both forms are entries
    of the catalog; Portuguese, like English, has one plural form)."""
    return _(singular) if n == 1 else _(plural)


def N_(message: str) -> str:
    """Marks a message for the catalog without translating it now (a constant translated
    where it is shown, with :func:`_`)."""
    return message
