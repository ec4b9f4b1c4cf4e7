// The study report's self-check: how many of its figures loaded (a browser test reads it).
window.addEventListener('load', function () {
  var imgs = document.querySelectorAll('img'), ok = 0;
  for (var i = 0; i < imgs.length; i++) {
    if (imgs[i].complete && imgs[i].naturalWidth > 0) ok++;
  }
  document.body.setAttribute('data-figures-loaded', ok + '/' + imgs.length);
});
