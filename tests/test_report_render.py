"""The HTML page of the report: Markdown rendered (lists, emphasis, tables, figures) and figure captions."""

import base64
from html.parser import HTMLParser

import pytest

from analysis.report.build import ReportConfig
from analysis.report.render import figure_caption, render_html


class HtmlOutline(HTMLParser):
    """What a reader sees in a page: list items, emphasis, tables, figures, and every text node."""

    def __init__(self, text):
        super().__init__()
        self.stack, self.texts, self.tables, self.images, self.links = [], [], 0, [], []
        self.items, self.strong, self.em, self.captions = [], [], [], []
        self.lists_after = {}  # heading text -> list items of the first list after that heading
        self._heading, self._list, self._open = None, None, {}
        self.feed(text)
        self.close()

    def handle_starttag(self, tag, attrs):
        if tag in ("img", "meta"):  # void elements
            if tag == "img":
                self.images.append(dict(attrs))
            return
        self.stack.append(tag)
        self._open[tag] = ""
        self.tables += tag == "table"
        if tag == "ul" and self._list is None and self._heading is not None and self._heading not in self.lists_after:
            self._list = self._heading
            self.lists_after[self._list] = []
        if tag == "a":
            self.links.append(dict(attrs).get("href"))

    def handle_endtag(self, tag):
        assert self.stack and self.stack[-1] == tag, f"</{tag}> closes {self.stack[-1:]}"
        self.stack.pop()
        text = " ".join(self._open.pop(tag).split())
        if tag in ("h1", "h2", "h3"):
            self._heading = text
        elif tag == "li":
            self.items.append(text)
            if self._list is not None:
                self.lists_after[self._list].append(text)
        elif tag == "ul" and "ul" not in self.stack:
            self._list = None  # only the first list after a heading
        elif tag == "strong":
            self.strong.append(text)
        elif tag == "em":
            self.em.append(text)
        elif tag == "figcaption":
            self.captions.append(text)

    def handle_data(self, data):
        if self.stack and self.stack[-1] in ("style", "title"):
            return
        self.texts.append(data)
        for tag in self._open:
            self._open[tag] += data


def assert_no_raw_markdown(page: HtmlOutline):
    for t in page.texts:
        assert "**" not in t, f"raw emphasis in {t!r}"
        assert not t.lstrip().startswith("- "), f"raw list item in {t!r}"


MD = """# relaxhover report: minnie

## Headline

- **physical** gyro sign: passive lost (altitude loss 4.20 m), no optimum found;
- **paper** gyro sign: passive recovered, optimum 1.50 m; a < b & c

Definitions: *ratio*: passive / optimal; *settle_time*: s after the last failure, |Omega| < 10 %

| gyro sign | passive [s] |
|---|---|
| physical | none in the sweep |
| paper | 0.50 |

![gamma_sweep](figures/gamma_sweep.png)

*Relaxed-hover spin rate against the damping.*

![not embedded](figures/elsewhere.png)
"""


def test_lists_emphasis_tables_and_figures():
    png = b"\x89PNG\r\n\x1a\n-fake-"
    page = HtmlOutline(render_html(MD, {"gamma_sweep": png}))
    assert page.lists_after["Headline"] == [
        "physical gyro sign: passive lost (altitude loss 4.20 m), no optimum found;",
        "paper gyro sign: passive recovered, optimum 1.50 m; a < b & c",
    ]
    assert page.strong == ["physical", "paper"]
    assert page.em[:2] == ["ratio", "settle_time"]
    assert page.tables == 1
    assert_no_raw_markdown(page)
    # the figure is embedded and keeps a link to its file; the caption is the emphasised line after it
    emb, other = page.images
    assert emb["src"] == "data:image/png;base64," + base64.b64encode(png).decode()
    assert emb["title"] == "figures/gamma_sweep.png"
    assert other["src"] == "figures/elsewhere.png"  # no bytes given: the file is linked, not embedded
    assert page.captions == [
        "Relaxed-hover spin rate against the damping. (figures/gamma_sweep.png)",
        "figures/elsewhere.png",
    ]
    assert page.links == ["figures/gamma_sweep.png", "figures/elsewhere.png"]
    assert "Relaxed-hover spin rate against the damping." in page.em


def test_raw_html_in_the_text_is_escaped():
    html = render_html("solver said <b>stop</b> & left\n", {})
    assert "<b>" not in html and "&lt;b&gt;stop&lt;/b&gt; &amp; left" in html


@pytest.mark.parametrize(
    "name",
    ["gamma_sweep", "delay_sweep", "ocp_vs_passive_paper"]
    + [f"passive_{sc}_{g}" for sc in ("double", "fig7", "triple") for g in ("physical", "paper")]
    + ["spinup_spin_family", "spinup_spin_basins", "spinup_reachable_yaw"],
)
def test_captions_say_what_the_figure_shows(name):
    cap = figure_caption(name, ReportConfig())
    assert name not in cap and name.replace("_", " ") not in cap
    assert len(cap.split()) >= 12
    if name.endswith(("_physical", "_paper")):
        assert f"{name.rpartition('_')[2]} gyro sign" in cap
    if name.startswith("passive_"):
        assert "passive controller" in cap and "Gamma = 0.0019 N m s/rad" in cap
        motors = "motors 2, 3 and 4" if "_triple_" in name else "motors 2 and 4"
        assert motors in cap
    if name == "gamma_sweep":
        assert "physical and paper gyro signs" in cap
        assert "paper gyro sign;" in figure_caption(name, ReportConfig(gyro_signs=("paper",)))
    if name == "passive_fig7_physical":
        assert "motors 2 and 4 at 1 s, motor 3 at 2 s" in cap


def test_unknown_figure_has_no_caption():
    with pytest.raises(ValueError, match="no caption"):
        figure_caption("passive_hover_paper", ReportConfig())


def test_closing_lines_state_the_verdicts_per_sign_and_mode():
    """The lines ``relaxhover report`` prints at the end: one per sign and failure mode, one per triple row."""
    from analysis.report.render import closing_lines

    sw = {
        "smallest_survived_delay": None,
        "smallest_survived_delay_lqr": 1.5,
        "optimal_bracket": {"certified_lost_up_to": None, "optimum_from": 1.0},
    }
    row = {
        "scenario": "triple",
        "gyro_sign": "physical",
        "passive_lost": True,
        "passive_loss_after_last_failure": 174.984,
        "best_response": {"text": "none found (not certified)"},
    }
    lines = closing_lines({"delay_sweep_modes": {"physical": {"brake": sw}}, "metrics_table": [row]})
    assert len(lines) == 2
    head = "smallest survived third-failure delay, physical, brake: passive none of the sweep, LQR 1.5 s"
    assert lines[0].startswith(head)
    assert lines[1] == (
        "simultaneous triple failure, physical: passive lost, loss 174.98 m; best possible response: "
        "none found (not certified)"
    )
