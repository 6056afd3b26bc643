# Sphinx configuration of the reproduction's site (`make book`): MyST-NB renders the
# executed notebooks as the pipeline wrote them; nothing is executed at build time.
project = "sigqd"
author = "sigqd"
extensions = ["myst_nb"]
nb_execution_mode = "off"          # the pipeline executed them; the site only shows them
nb_output_stderr = "remove"         # progress bars and warnings: kept in the record, not here
nb_merge_streams = True
nb_render_markdown_format = "myst"  # Markdown outputs (Table 1, the claims) with their tables
myst_enable_extensions = ["colon_fence", "dollarmath"]
myst_heading_anchors = 4           # GitHub-style anchors, so links between pages work both ways
html_theme = "sphinx_book_theme"
html_title = "sigqd: Generalizing Diversity with the Signature Transform, reproduced"
html_theme_options = {"show_navbar_depth": 1, "home_page_in_toc": True}
html_static_path: list = []
exclude_patterns = ["_build"]
suppress_warnings = ["myst.header"]
