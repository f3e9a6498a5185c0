# Slova serveru a generátoru Diaphane, která čte účastník (čeština).
# Každá zpráva musí existovat i v ostatních locales/*/server.ftl (kontroluje to test).
# Stránka účastníka má vlastní katalog, participant.ftl.

## Kostra stránky

page-loading = Načítání…
page-noscript = Tato studie potřebuje JavaScript. Zapněte jej prosím, nebo otevřete odkaz v jiném prohlížeči.

## Stránky místo studie

page-not-found-title = Nenalezeno
page-not-found-text = Na této adrese nic není.
page-not-allowed-title = Nepovoleno
page-not-allowed-text = Tato adresa takový požadavek nepřijímá.
study-not-found-title = Studie nenalezena
study-not-found-text = Na této adrese žádná studie není. Zkontrolujte prosím odkaz, který jste dostali.
study-not-open-title = Tato studie není otevřená
study-not-open-text = Tato studie teď nepřijímá účastníky. Pokud jste přišli z panelu, jako je Prolific, vraťte prosím studii tam. Děkujeme za váš zájem.
study-taken-title = Děkujeme
study-taken-text = Této studie jste se již zúčastnili; lze ji absolvovat jen jednou.
study-withdrawn-title = Odstoupili jste
study-withdrawn-text = Ze studie jste odstoupili; nic dalšího se nezaznamenává. Děkujeme za váš čas.
link-unusable-title = Tento odkaz nelze použít
link-unusable-text = V tomto odkazu chybí něco, co studie potřebuje. Otevřete prosím studii znovu z místa, kde jste odkaz dostali; pokud se to opakuje, kontaktujte výzkumníka.
in-progress-title = Již probíhá
in-progress-text = Tato studie je již otevřená v jiné kartě nebo prohlížeči. Pokračujte prosím tam, nebo ji zavřete a tuto stránku načtěte znovu.
try-later-title = Zkuste to prosím za minutu
try-later-text = Studii se teď nepodařilo otevřít, a to bez vaší viny. Načtěte prosím tuto stránku za minutu znovu; pokud se to opakuje, kontaktujte výzkumníka.
pilot-finished-title = Pilotní běh dokončen
pilot-finished-text = Tento pilotní běh je dokončen. Jeho odpovědi jsou vedeny odděleně od dat: stránka studie v přehledu jej uvádí jako pilotní a jedním kliknutím jej smaže. Další pilotní běh spustíte odtud.

## Obrazovka souhlasu: co nepíše výzkumník

default-consent = Tato studie zkoumá, jak lidé na obrazovce vnímají tvar a hloubku poloprůhledných objektů. Budete natáčet malé ukazatele, rozhodovat, který ze dvou popisků je blíže k povrchu, a přepisovat krátká slova. Účast je dobrovolná: kdykoli můžete skončit odkazem „Odstoupit ze studie“ na každé obrazovce nebo zavřením stránky. Data jsou uložena bez vašeho jména a slouží pouze k výzkumu.
consent-duration = { $minutes ->
    [one] Trvá asi { $minutes } minutu.
    [few] Trvá asi { $minutes } minuty.
   *[other] Trvá asi { $minutes } minut.
}
recorded-answers = Vaše odpověď na každou otázku a jak dlouho vám trvala.
recorded-age-gender = Váš věk a pohlaví, jak je uvedete.
recorded-ids-prolific = Vaše ID v Prolificu a ID této studie a relace v Prolificu, které Prolific přidává do odkazu.
recorded-ids-link = ID, která nese odkaz, jenž jste dostali, pokud nějaká: ID v panelu a ID studie a relace panelu.
recorded-device = Vaše zařízení: velikost obrazovky a okna prohlížeče, poměr pixelů, zda používáte myš nebo dotyk, a identifikační text prohlížeče (user-agent: prohlížeč, verze a operační systém); znovu pokaždé, když se některý z těchto údajů během studie změní.
recorded-signals = Během zobrazení každého obrázku: jak velký byl zobrazen, zda byla stránka skrytá nebo ztratila zaměření, jak často a jak dlouho, a zda se měnila velikost okna nebo nebyl dostupný server.
recorded-signals-fullscreen = Během zobrazení každého obrázku: jak velký byl zobrazen, zda byla stránka skrytá nebo ztratila zaměření, jak často a jak dlouho, zda se měnila velikost okna nebo nebyl dostupný server, a jak často byl opuštěn režim celé obrazovky.
recorded-times = Kdy jste začali, kdy jste byli naposledy aktivní a kdy jste skončili nebo odstoupili.
recorded-browser = V tomto prohlížeči, dokud nejsou uloženy: vaše odpovědi a náhodný klíč, který brání tomu, aby vás opětovné načtení přihlásilo dvakrát (ukládá se i s vašimi daty).
recorded-reports = Krátká technická zpráva, pokud se obrázek nenačte nebo stránka narazí na chybu, aby šlo problém opravit.
recorded-address = Vaše síťová adresa se používá jen v paměti serveru, k omezení počtu požadavků z jedné sítě; s vašimi daty se neukládá.
rights-withdraw = Kdykoli můžete bez udání důvodu odstoupit odkazem „Odstoupit ze studie“ na každé obrazovce a zvolit, zda se dosavadní odpovědi ponechají, nebo smažou. Po udělení souhlasu uvidíte kód pro odstoupení: s ním můžete později požádat výzkumníka o smazání svých dat, aniž byste mu sdělovali cokoli dalšího.
rights-retention-none = ID, podle kterých by vás šlo poznat (ID panelu a identifikační text prohlížeče), se uchovávají, dokud je výzkumník nesmaže; vaše odpovědi se uchovávají pro výzkum.
rights-retention-days = { $days ->
    [one] ID, podle kterých by vás šlo poznat (ID panelu a identifikační text prohlížeče), se smažou { $days } den po uzavření studie; vaše odpovědi se bez nich uchovají pro výzkum.
    [few] ID, podle kterých by vás šlo poznat (ID panelu a identifikační text prohlížeče), se smažou { $days } dny po uzavření studie; vaše odpovědi se bez nich uchovají pro výzkum.
   *[other] ID, podle kterých by vás šlo poznat (ID panelu a identifikační text prohlížeče), se smažou { $days } dní po uzavření studie; vaše odpovědi se bez nich uchovají pro výzkum.
}

## Kontroly pozornosti, které stránka píše na jejich podněty

attention-shape = Jen u tohoto obrázku: nastavte ukazatel tak, aby mířil přímo na vás (celý kruh).
attention-depth = Jen u tohoto obrázku: zvolte „{ $word }“.
