"""Writing a report's pages: a planned page's figure with its caption, its footer, the PDF (no date in it)."""

from __future__ import annotations

from .. import style
from ..plots import caption

__all__ = ["METADATA", "write_pages", "add_footer", "made", "footer"]


#: The report's metadata (no date: the same folders give the same bytes)
METADATA = {"Creator": "rzda-compare", "CreationDate": None}


def add_footer(fig, footer):
    """A page's footer ``(left, right)`` (:func:`footer`), in the bottom margin."""
    fig.text(0.03, 0.012, footer[0], fontsize=7, color="0.4")
    fig.text(0.97, 0.012, footer[1], fontsize=7, color="0.4", ha="right")


def write_pages(pages, path):
    """Draw ``(figure, footer)`` pages into the PDF ``path``."""
    import matplotlib.pyplot as plt
    from matplotlib.backends.backend_pdf import PdfPages

    with style.context(), PdfPages(path, metadata=METADATA) as out:
        for fig, footer in pages:
            add_footer(fig, footer)
            out.savefig(fig)
            plt.close(fig)


def made(page):
    """A planned study page's figure, with its caption."""
    fig = page.make()
    if page.caption:
        caption(fig, page.caption)
    return fig


def footer(section, i, n):
    """The footer of page index ``i`` (from 0) of ``n``: its section and number."""
    return f"rzda-compare report  ·  {section}", f"page {i + 1} of {n}"
