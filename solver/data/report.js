// The study report's self-check, read by a browser test (tests/test_study_snakemake.py):
// how many figures loaded, how many are blank (one colour throughout), how many are cut
// off by the window's right edge, and by how many pixels the page is wider than the
// window (a table or figure a reader would have to scroll sideways for).
window.addEventListener('load', function () {
  var imgs = document.querySelectorAll('img'), ok = 0, blank = 0, clipped = 0;
  var width = document.documentElement.clientWidth;
  for (var i = 0; i < imgs.length; i++) {
    var im = imgs[i];
    if (!(im.complete && im.naturalWidth > 0)) continue;
    ok++;
    var r = im.getBoundingClientRect();
    if (r.width < 1 || r.height < 1 || r.left < -1 || r.right > width + 1) clipped++;
    try {
      var c = document.createElement('canvas');
      c.width = Math.min(im.naturalWidth, 400);
      c.height = Math.max(1, Math.round(c.width * im.naturalHeight / im.naturalWidth));
      var g = c.getContext('2d');
      g.drawImage(im, 0, 0, c.width, c.height);
      var d = g.getImageData(0, 0, c.width, c.height).data, same = true;
      for (var k = 4; k < d.length; k += 4) {
        if (d[k] !== d[0] || d[k + 1] !== d[1] || d[k + 2] !== d[2]) { same = false; break; }
      }
      if (same) blank++;
    } catch (e) {
      blank = -1;  // the pixels could not be read: say so rather than pass
    }
  }
  var b = document.body;
  b.setAttribute('data-figures-loaded', ok + '/' + imgs.length);
  b.setAttribute('data-figures-blank', String(blank));
  b.setAttribute('data-figures-clipped', String(clipped));
  b.setAttribute('data-page-overflow',
                 String(Math.max(0, document.documentElement.scrollWidth - width)));
});
