"""What a Meshcat replay page shows besides the scene: a title, a key and the simulated time.

Meshcat's standalone page (``Meshcat.StaticHtml``) holds the viewer and the recorded animation,
titled "Drake MeshCat", with no word of what is drawn. `annotate_page` names the run in the
page's title and in a small panel over the scene, adds the key to the scene's colours and
markers, and a readout of the simulated time while the animation plays (the viewer's animation
time, read from ``viewer.animator``, plus the record's start time).
"""

from __future__ import annotations

import html

__all__ = ["annotate_page", "OVERLAY_ID", "HOOP_KEY", "JUGGLER_KEY"]

#: The id of the panel `annotate_page` adds (a test looks for it).
OVERLAY_ID = "drake-hoop-overlay"

#: The key of the hoop scene: (CSS colour, shape, meaning); the mode colours are those of
#: `drake_hoop.hoop.figures.MODE_COLORS`.
HOOP_KEY = (
    ("#1f77b4", "ball", "S1: rolling on the outer hoop"),
    ("#d62728", "ball", "S2: free flight"),
    ("#2ca02c", "ball", "S3: rolling on the inner hoop"),
    ("#1f77b4", "dot", "recent path, in the mode's colour"),
    ("#ffffff", "bar", "stripe on the ball: its spin"),
    ("#ff7f0e", "bar", "block on the outer rim and (light blue) spoke: the hoops' angle theta"),
)

#: The key of the juggler scene (see `drake_hoop.viz.scenes.JugglerScene`).
JUGGLER_KEY = (
    ("#1f77b4", "ball", "ball"),
    ("rgba(214, 39, 40, 0.35)", "ball", "reference ball r1 (translucent)"),
    ("#2ca02c", "bar", "piston"),
    ("#737373", "bar", "rod"),
)

_STYLE = f"""
#{OVERLAY_ID} {{ position: fixed; top: 8px; left: 8px; z-index: 10; max-width: 45vw;
  font: 13px/1.35 sans-serif; color: #222; background: rgba(255, 255, 255, 0.85);
  border: 1px solid #bbb; border-radius: 4px; padding: 6px 9px; pointer-events: none; }}
#{OVERLAY_ID} .title {{ font-weight: bold; }}
#{OVERLAY_ID} .time {{ font-family: monospace; font-size: 15px; margin: 2px 0 4px; }}
#{OVERLAY_ID} .key {{ display: flex; align-items: center; gap: 6px; }}
#{OVERLAY_ID} .ball, #{OVERLAY_ID} .dot, #{OVERLAY_ID} .bar {{ display: inline-block;
  flex: none; border: 1px solid #555; }}
#{OVERLAY_ID} .ball {{ width: 11px; height: 11px; border-radius: 50%; }}
#{OVERLAY_ID} .dot {{ width: 5px; height: 5px; border-radius: 50%; margin: 0 3px; }}
#{OVERLAY_ID} .bar {{ width: 13px; height: 5px; }}
"""

# The viewer's animator keeps the animation's time (the latest of its clips, also once they have
# finished) in ``time``, which its own time scrubber shows.
_SCRIPT = """
(function () {
  var start = %(start)r, readout = document.getElementById("%(id)s-time");
  function show() {
    var ok = typeof viewer !== "undefined" && viewer.animator;
    var t = ok ? viewer.animator.time : 0;
    readout.textContent = "t = " + (start + t).toFixed(3) + " s";
  }
  show();
  setInterval(show, 50);
})();
"""


def annotate_page(page: str, title: str, key=(), start_time: float = 0.0) -> str:
    """Meshcat's standalone page ``page`` with ``title``, the ``key`` and a time readout.

    Parameters
    ----------
    page : str
        The HTML of ``Meshcat.StaticHtml()``.
    title : str
        Names the run: the page's ``<title>`` and the panel's first line.
    key : sequence of (str, str, str)
        (CSS colour, shape ``"ball"``, ``"dot"`` or ``"bar"``, meaning) per entry, e.g.
        `HOOP_KEY`.
    start_time : float
        Simulated time of the animation's first frame, s (the readout adds it).

    Returns
    -------
    str
    """
    if "</body>" not in page:
        raise ValueError("not a Meshcat page: it has no </body>")
    esc = html.escape
    rows = "".join(f'<div class=key><span class={esc(shape)} style="background: {esc(colour)}">'
                   f"</span>{esc(meaning)}</div>" for colour, shape, meaning in key)
    panel = (f"<style>{_STYLE}</style><div id={OVERLAY_ID}><div class=title>{esc(title)}</div>"
             f'<div class=time id="{OVERLAY_ID}-time">t = {float(start_time):.3f} s</div>{rows}'
             f"</div><script>{_SCRIPT % {'start': float(start_time), 'id': OVERLAY_ID}}</script>")
    page = page.replace("<title>Drake MeshCat</title>", f"<title>{esc(title)}</title>", 1)
    head, _, tail = page.rpartition("</body>")
    return f"{head}{panel}\n</body>{tail}"
