"""First-party hedgehog plugins, registered through entry points like any third-party package."""
