import pytest

pytestmark = pytest.mark.browser


def test_chromium_renders_a_page(page, tmp_path):
    html = tmp_path / "p.html"
    html.write_text("<canvas id=c width=8 height=8></canvas><script>"
                    "const g=document.getElementById('c').getContext('2d');"
                    "g.fillStyle='#f00';g.fillRect(0,0,8,8);window.done=1;</script>")
    page.goto(html.as_uri())
    page.wait_for_function("window.done === 1")
    rgba = page.evaluate("Array.from(document.getElementById('c').getContext('2d')"
                         ".getImageData(4,4,1,1).data)")
    assert rgba == [255, 0, 0, 255]
