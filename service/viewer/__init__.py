"""The browser viewer: one self-contained page (three.js vendored in ``static/three``, MIT), served
at ``/viewer`` (``routes``) and written offline by ``forcegrasp view`` (``page.build_page``)."""
