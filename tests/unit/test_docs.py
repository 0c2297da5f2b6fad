"""The README and docs/ as a reader follows them: the README stays a short
door (at most 250 lines), and every relative link in it and in docs/ leads
to a file of the repository and, with an anchor, to a heading there."""

from pathlib import Path
import re
import unittest

ROOT = Path(__file__).resolve().parents[2]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
# [text](target) where the target is no URL.
LINK = re.compile(r"\]\((?!https?:|mailto:)([^)\s]+)\)")


def heading_anchor(heading):
    """The anchor GitHub gives a Markdown heading: lower case, punctuation
    dropped, spaces made hyphens."""
    text = re.sub(r"[^\w\- ]", "", heading.strip().lower())
    return text.replace(" ", "-")


def anchors(page):
    """Every heading anchor of a page, outside its code blocks."""
    found, in_code = set(), False
    for line in page.read_text().splitlines():
        if line.startswith("```"):
            in_code = not in_code
        elif not in_code and line.startswith("#"):
            found.add(heading_anchor(line.lstrip("#")))
    return found


class TestDocs(unittest.TestCase):
    def test_the_readme_is_at_most_250_lines(self):
        lines = len((ROOT / "README.md").read_text().splitlines())
        self.assertLessEqual(lines, 250)

    def test_the_anchor_rule_on_a_known_heading(self):
        self.assertEqual(
            heading_anchor(" Contacts judged by ISO/TS 15066 Annex A"),
            "contacts-judged-by-isots-15066-annex-a")
        self.assertEqual(
            heading_anchor("The shield: power and force limiting near, "
                           "SSM far (`pfl`)"),
            "the-shield-power-and-force-limiting-near-ssm-far-pfl")

    def test_every_relative_link_leads_somewhere(self):
        broken = []
        for page in PAGES:
            for target in LINK.findall(page.read_text()):
                path, _, anchor = target.partition("#")
                linked = (page.parent / path).resolve() if path else page
                if not linked.exists():
                    broken.append(f"{page.name}: {target} (no file)")
                elif anchor and linked.suffix == ".md" and \
                        anchor not in anchors(linked):
                    broken.append(f"{page.name}: {target} (no heading)")
        self.assertEqual(broken, [])
        self.assertGreater(sum(len(LINK.findall(p.read_text()))
                               for p in PAGES), 20)


if __name__ == "__main__":
    unittest.main()
