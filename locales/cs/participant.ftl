# Stránka účastníka (web/static/*.js, přes web/static/i18n.js), česky.
# Každá zpráva má dvojče v locales/en/participant.ftl se stejnými atributy
# (kontroluje web/tests/i18n.test.mjs). Počty: one (1), few (2–4), other (0, 5+).
# Proměnné v „uvozovkách“ a kódy jsou cizí text (popisky v obrázku, co účastník
# napsal, kódy): stránka je ukazuje doslova.

## Společná slova

loading = Načítá se…
one-moment = Okamžik…
continue = Pokračovat
confirm = Potvrdit
saving = Ukládá se…
retry = Zkusit znovu
notice-ok = OK
contact-label = Máte otázky?
thanks-title = Děkujeme
ended-title = Vaše účast skončila
ended-thanks = Děkujeme, že jste se zúčastnili.
ended-text = Vaše účast skončila. Děkujeme.
link-invalid = Tento odkaz na studii už neplatí. Otevřete prosím studii znovu z odkazu, který jste dostali.
pilot-banner = Pilotní běh: toto sezení se vede odděleně od dat a statistiky studie ani výchozí exporty ho nezahrnují.

## Řečeno jednou nad každou obrazovkou, a když server není dostupný

storage-refused = Tento prohlížeč stránce nedovolí uchovat vaše odpovědi, pokud kartu zavřete nebo znovu načtete. Dokud karta zůstane otevřená, nic se neztratí: nechte ji prosím otevřenou až do konce studie.
connection-lost = Spojení se serverem studie se přerušilo. Nic z toho, co jste udělali, se neztratilo: stránka to zkouší dál a sama pokračuje, jakmile server odpoví. Nechte ji prosím otevřenou.

## Uvítání a souhlas

closed-title = Tato studie není otevřená
closed-text = Tato studie teď nepřijímá účastníky. Děkujeme za váš zájem.
consent-agree = Souhlasím s účastí
consent-decline = Nesouhlasím
consent-changed = Informace o souhlasu se od otevření této stránky změnily. Přečtěte si je prosím znovu, než vyjádříte souhlas.
consent-failed = Váš souhlas se nepodařilo uložit; zkuste to prosím znovu.
recorded-heading = Co tato studie zaznamenává
join-closed = Tato studie teď nepřijímá účastníky.
join-full = Tato studie už má všechny účastníky, které potřebuje. Děkujeme za váš zájem.
join-already = Této studie jste se už zúčastnili; lze ji absolvovat jen jednou.
join-conflict = Tuto studii jste už začali na jiném zařízení nebo v jiném prohlížeči. Pokračujte prosím tam, nebo níže zadejte svůj kód pro pokračování.
join-failed = Přihlášení se nezdařilo. Pokud se to bude opakovat, obraťte se prosím na výzkumníka.
join-too-many =
    Z vaší sítě se do této studie v krátké době přihlásilo mnoho lidí. Zkuste to prosím znovu asi za { $minutes ->
        [one] minutu
        [few] { $minutes } minuty
       *[other] { $minutes } minut
    }.

## Pokračování jinde s kódem pro pokračování

resume-elsewhere = Začali jste na jiném zařízení nebo v jiném prohlížeči? Pokračujte s kódem pro pokračování
resume-code-label = Kód pro pokračování
resume-placeholder = ABCDE-FGHJK
resume-empty = Zadejte prosím kód pro pokračování, který se vám ukázal, když jste vyjádřili souhlas.
resume-not-found = Žádná účast nemá tento kód pro pokračování. Zkontrolujte ho prosím.
resume-ended = Tato účast skončila: této studie jste se už zúčastnili.
resume-failed = Kód se nepodařilo ověřit. Pokud se to bude opakovat, obraťte se prosím na výzkumníka.
resume-too-many =
    Z vaší sítě bylo vyzkoušeno příliš mnoho kódů. Zkuste to prosím znovu asi za { $minutes ->
        [one] minutu
        [few] { $minutes } minuty
       *[other] { $minutes } minut
    }.
resume-code-title = Váš kód pro pokračování
resume-code-text = Pokud budete potřebovat pokračovat na jiném zařízení nebo v jiném prohlížeči, otevřete tam odkaz na studii a zadejte tento kód. Zapište si ho prosím: ukazuje se jen teď.
resume-code-here = Na tomto zařízení ho nepotřebujete: studie si vás pamatuje.

## Kód pro odstoupení: ukázaný s kódem pro pokračování a dole na každé obrazovce

withdrawal-code-title = Váš kód pro odstoupení
withdrawal-code-text = Toto je jiný kód. S ním můžete později výzkumníka požádat o smazání svých dat, i po skončení studie. Ukazuje se také dole na každé obrazovce studie.
withdrawal-code-line = Kód pro odstoupení: { $code } — s ním můžete později požádat výzkumníka o smazání svých dat.

## Odmítnutí a příliš malá obrazovka

declined-title = Děkujeme za váš čas
declined-text = Rozhodli jste se nezúčastnit a nic o vás nebylo uloženo. Tuto stránku můžete zavřít.
declined-panel = Pokud jste přišli z Prolificu, vraťte tam prosím studii, aby vaše místo mohl dostat někdo jiný.
too-small-title = Tato studie potřebuje větší obrazovku
too-small-text = Její obrázky potřebují obrazovku alespoň { $minWidth } × { $minHeight } pixelů a tato má { $width } × { $height }. Otevřete prosím odkaz na větším zařízení (počítači nebo tabletu). Nic nebylo uloženo.

## O vás

register-title = O vás
age-label = Váš věk v letech
age-error = Zadejte prosím svůj věk v celých letech (16 až 120).
gender-legend = Pohlaví
gender-female = Žena
gender-male = Muž
gender-other = Jiné
gender-none = Nechci uvádět
gender-error = Vyberte prosím jednu možnost (nebo „{ gender-none }“).
register-failed = Vaše odpovědi se nepodařilo uložit. Zkontrolujte je prosím a zkuste to znovu.
register-conflict = Vaše odpovědi zatím nelze uložit: nejdříve prosím vyjádřete souhlas s účastí.

## Části studie a jejich pokyny

part-shape = Tvar
part-depth = Hloubka
part-text = Text
loading-instructions = Načítají se pokyny…
instructions-shape-touch = Na povrchu předmětu je malý ukazatel (kotouček s jehlou). Otáčejte jím, dokud kotouček neleží naplocho na povrchu a jehla z něj netrčí kolmo, jako špendlík zapíchnutý do povrchu. Položte prst do přerušovaného kroužku kolem ukazatele a táhněte; zvětšený ukazatel v rohu ukazuje stejnou orientaci. Až bude sedět, klepněte na { confirm }.
instructions-shape-keys = Na povrchu předmětu je malý ukazatel (kotouček s jehlou). Otáčejte jím, dokud kotouček neleží naplocho na povrchu a jehla z něj netrčí kolmo, jako špendlík zapíchnutý do povrchu. Táhněte po ukazateli myší, nebo použijte šipky; zvětšený ukazatel v rohu ukazuje stejnou orientaci. Až bude sedět, stiskněte { confirm } (nebo Enter).
instructions-depth-touch = V předmětu nebo u něj jsou dva popisky. Rozhodněte, který z nich je blíže k povrchu předmětu: ten, jehož střed je od povrchu méně vzdálený při pohledu přímo do obrázku, ať je před povrchem, nebo za ním. Klepněte na jeho tlačítko.
instructions-depth-keys = V předmětu nebo u něj jsou dva popisky. Rozhodněte, který z nich je blíže k povrchu předmětu: ten, jehož střed je od povrchu méně vzdálený při pohledu přímo do obrázku, ať je před povrchem, nebo za ním. Zvolte jeho tlačítko (nebo stiskněte 1 či 2).
instructions-text-touch = Na předmětu je napsané slovo. Napište ho a klepněte na { confirm }. Pokud ho nemůžete přečíst, zvolte „{ text-unreadable }“.
instructions-text-keys = Na předmětu je napsané slovo. Napište ho a stiskněte { confirm } (nebo Enter). Pokud ho nemůžete přečíst, zvolte „{ text-unreadable }“.
instructions-count =
    { $count ->
        [one] Jedna otázka.
        [few] { $count } otázky.
       *[other] { $count } otázek.
    }
instructions-practice =
    Nejdříve { $practice ->
        [one] jedna cvičná otázka, po níž se ukáže její odpověď
        [few] { $practice } cvičné otázky, po každé se ukáže její odpověď
       *[other] { $practice } cvičných otázek, po každé se ukáže její odpověď
    }; potom { $count ->
        [one] jedna otázka.
        [few] { $count } otázky.
       *[other] { $count } otázek.
    }
begin = Začít
begin-practice = Začít cvičení
example-caption-practice = Cvičná otázka se týká tohoto obrázku; její odpověď se ukáže po ní.
example-caption-shape = Příklad: správně nastavený ukazatel (oranžový kotouček, modrá jehla): kotouček leží naplocho na povrchu, jehla z něj trčí kolmo ven.
ball-label = Koule s pěti správně nastavenými ukazateli: každý kotouček leží naplocho na kouli tam, kde sedí
ball-caption = Na kouli, správně nastavené ukazatele: každý kotouček leží naplocho na povrchu tam, kde sedí, a vypadá užší tam, kde se povrch stáčí pryč.
depth-picture-label = Pohled z boku: popisek { depth-picture-a } těsně před povrchem, popisek { depth-picture-b } daleko před ním. { depth-picture-a } je blíže k povrchu.
depth-picture-caption = Pohled z boku: { depth-picture-a } je blíže k povrchu než { depth-picture-b }. Za povrchem je to stejné.
depth-picture-a = A
depth-picture-b = B
depth-picture-you = vy
depth-picture-surface = povrch

## Otázka

loading-picture = Načítá se další obrázek…
loading-picture-again = Obrázek se načítá znovu…
picture-preparing = Obrázek se připravuje…
picture-unavailable-retry = Tento obrázek teď nelze načíst; zkouší se to znovu…
picture-damaged-retry = Obrázek byl poškozený; načítá se znovu…
picture-alt = Obrázek k této otázce
practice-tag = Cvičení · { $part }
practice-not-counted = Tato otázka se nepočítá.
progress-count = { $part } · { $at } z { $total }
progress-label = { $part }: postup
small-window-turn-title = Otočte prosím telefon
small-window-larger-title = Zvětšete prosím okno
small-window-turn =
    { $to ->
        [sideways] Na šířku
       *[upright] Na výšku
    } ukáže obrazovka obrázek dost velký. Otázka tu počká a čas, který to zabere, se nepočítá.
small-window-larger = Obrázek se do tohoto okna nevejde ve velikosti, kterou studie potřebuje. Otázka tu počká a čas, který to zabere, se nepočítá.
shape-question = Otáčejte ukazatelem, dokud jeho kotouček neleží naplocho na povrchu, a pak potvrďte.
gauge-label-keys = Ukazatel: táhněte jím, nebo ho otáčejte šipkami; Enter potvrdí
gauge-label-touch = Ukazatel: otáčejte jím tažením uvnitř jeho kroužku
depth-question = Který popisek je blíže k povrchu předmětu (před ním, nebo za ním)?
depth-choice =
    „{ $label }“ ({ $side ->
        [left] vlevo
       *[right] vpravo
    }) je blíže
text-question =
    { $side ->
        [left] Na popisku vlevo je napsáno:
        [right] Na popisku vpravo je napsáno:
       *[object] Na popisku na předmětu je napsáno:
    }
text-label = Na popisku je napsáno
text-hint = Napište, co čtete, nebo zvolte „{ text-unreadable }“.
text-hint-empty = Napište prosím popisek, nebo zvolte „{ text-unreadable }“.
text-unreadable = Nedokážu přečíst
saving-answers = Ukládají se vaše odpovědi…

## Zpětná vazba ke cvičení

feedback-title = Jak se vám dařilo
feedback-shape =
    { $grade ->
        [good] Dobré nastavení.
        [close] Skoro.
       *[off] Ne tak docela: podívejte se znovu, jak se tam povrch stáčí.
    } Váš ukazatel se od skutečné orientace povrchu liší o { $off }°. Pod { $good }° je to dobré; pod { $close }° skoro.
feedback-depth =
    { $correct ->
        [yes] Správně.
       *[no] Ne tak docela.
    } Blíže k povrchu je popisek „{ $label }“ ({ $side ->
        [left] vlevo
       *[right] vpravo
    }).
feedback-text =
    { $correct ->
        [yes] Správně.
       *[no] Napsali jste „{ $typed }“.
    } Na tomto popisku je napsáno „{ $text }“.
feedback-text-unreadable = Nedokázali jste ho přečíst. Na tomto popisku je napsáno „{ $text }“.
comparison-label = Váš ukazatel vedle skutečné orientace povrchu, rozdíl { $off }°
comparison-yours = Vaše nastavení
comparison-truth = Povrch
comparison-caption = Zelený kotouček, červená jehla: vaše nastavení. Oranžový kotouček, modrá jehla: skutečná orientace povrchu v místě ukazatele, v obrázku zakroužkovaném červeně.
feedback-next = Další cvičná otázka
feedback-last = Začít otázky
feedback-counted = Otázky, které následují, se počítají a zpětnou vazbu nedávají.

## Odpovědi, které server nepřijal

refused-title = Odpověď nebyla přijata
refused-text = Server studie nepřijal vaši odpověď na jednu otázku.
refused-again = Tato otázka se teď položí znovu.
refused-button = Odpovědět znovu
refused-ended = Vaši odpověď se nepodařilo uložit. Děkujeme, že jste se zúčastnili.

## Konec

done-title = Děkujeme!
done-text = Studii jste dokončili. Váš kód o dokončení:
copy-code = Zkopírovat kód
copied = Zkopírováno.
done-redirect = Vracíme vás na panel…
done-redirect-now = Pokračovat hned

## Potíže: čekání, které neskončilo samo

problem-error-title = Na této stránce se něco pokazilo
problem-error-text = Stránka narazila na chybu, vaší vinou to není.
picture-failed-title = Tento obrázek se nepodařilo načíst
picture-failed-preparing = Obrázek k další otázce nedorazil: serveru studie trvala jeho příprava příliš dlouho.
picture-failed-unreachable = Obrázek k další otázce nedorazil: server studie nebyl dostupný.
picture-failed-damaged = Obrázek k další otázce nedorazil: přicházel stále poškozený.
picture-failed-unavailable = Obrázek k další otázce nedorazil: server studie ho teď nemohl poskytnout.
finish-failed-title = Vaše odpovědi se nepodařilo uzavřít
finish-failed-text = Všechny odpovědi jsou uložené, ale studii se teď nepodařilo uzavřít.
language-failed-title = Studii se nepodařilo načíst
language-failed-text = Texty stránky ze serveru studie nedorazily.
withdraw-failed-title = Vaše odstoupení se nepodařilo odeslat
withdraw-failed-text = Server studie nebyl dostupný, aby vaše odstoupení zaznamenal. Zkuste to prosím znovu, nebo napište výzkumníkovi: odstoupení může zařídit ručně.
problem-pending =
    Vaše dosavadní odpovědi se uchovávají v této kartě ({ $pending ->
        [one] jedna ještě čeká na odeslání
        [few] { $pending } ještě čekají na odeslání
       *[other] { $pending } ještě čeká na odeslání
    }): nechte ji prosím otevřenou.
problem-nothing-lost = Nic z toho, co jste odpověděli, se neztratilo.
problem-reference = Pokud se to bude opakovat, dejte prosím vědět výzkumníkovi a uveďte toto označení: { $reference }

## Odstoupení

withdraw-link = Odstoupit ze studie
withdraw-title = Odstoupit ze studie
withdraw-text = Účast můžete kdykoli ukončit, bez udání důvodu a bez jakékoli újmy.
withdraw-choice = Vyberte prosím, co se stane s odpověďmi, které jste dosud dali:
withdraw-keep = Odstoupit a ponechat mé odpovědi
withdraw-delete = Odstoupit a smazat mé odpovědi
withdraw-back = Vrátit se do studie
withdrawn-title = Odstoupili jste
withdrawn-text = Ze studie jste odstoupili; nic dalšího se nezaznamená.
withdrawn-erased = Vaše odpovědi byly smazány.
withdrawn-kept = Vaše odpovědi zůstávají studii.
withdrawn-panel = Vraťte prosím studii na Prolificu („Return submission“), abyste nebyli označeni jako ti, kdo ji opustili, a vaše místo mohl dostat někdo jiný.
withdrawn-code = Pokud jste byli požádáni o kód jako doklad účasti, je to { $code }.

## Strana popisku, kde obrázek popisky nepojmenoval

side-left = levý
side-right = pravý
