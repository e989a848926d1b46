"""The default configuration files, installed as the package data ``coaxgcs.configs``.

Edit the TOML files here in a checkout; ``coaxgcs init DIR`` copies them out of an installed
package. Read them through :data:`coaxgcs.config.CONFIG_DIR`, never through this module.
"""
